"""`diffproxy generators`: list the generators and their parameter spaces."""

from __future__ import annotations

import argparse
import json

from .. import generators

NAME = "generators"
HELP = "list the pattern generators and their parameters"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")


def run(args: argparse.Namespace) -> int:
    gens = [generators.get(n) for n in generators.names()]
    if args.json:
        print(json.dumps({g.name: {"description": g.description, "stochastic": g.stochastic,
                                   "fingerprint": g.space.fingerprint(), "params": g.space.to_json()}
                          for g in gens}, indent=2))
        return 0
    for g in gens:
        print(f"{g.name}: {g.description}")
        for s in g.space:
            rng = f"{s.choices}" if s.kind == "choice" else f"[{s.low}, {s.high}]"
            print(f"  {s.name:<28} {s.kind:<6} range {rng:<14} artist [{s.artist_low}, {s.artist_high}]"
                  f"  default {s.default}")
    return 0
