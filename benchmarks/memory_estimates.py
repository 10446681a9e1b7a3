"""Memory estimates against the real peak (issue 16): `diffproxy render` at a few resolutions, each
in its own process, its peak RSS (`wait4` resource usage) beside `render_estimate_bytes`, the figure
`render` compares with free memory before it starts. The estimate must stay above the peak (a
render it lets start must fit) without being far above it (a render that fits must not be refused).

    nice .venv/bin/python benchmarks/memory_estimates.py [--res 256 512 1024] [--graph red_brick]

Prints JSON: per resolution the estimate, the measured peak, their ratio and the wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from diffproxy.graph import load_graph
from diffproxy.graph.memory import render_estimate_bytes

GiB = 2**30


def measure(graph: str, res: int, tile: int) -> tuple[int, float]:
    """(peak RSS bytes, wall seconds) of one `diffproxy render` in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "diffproxy.cli", "render", str(graph), "--res", str(res),
                "--tile", str(tile), "-o", str(Path(tmp) / "out")]
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - t0
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"render at {res} failed: {proc.stderr.read().decode()}")
        return usage.ru_maxrss * 1024, seconds   # Linux reports kilobytes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[256, 512, 1024])
    ap.add_argument("--tile", type=int, default=2)
    ap.add_argument("--graph", default="red_brick", help="a graph file or a bundled example's name")
    args = ap.parse_args()
    graph = load_graph(args.graph)
    rows = []
    for res in args.res:
        estimate = render_estimate_bytes(len(graph.nodes), res, args.tile)
        peak, seconds = measure(args.graph, res, args.tile)
        rows.append({"res": res, "estimate_gib": round(estimate / GiB, 3), "peak_rss_gib": round(peak / GiB, 3),
                     "estimate_over_peak": round(estimate / peak, 2), "seconds": round(seconds, 1)})
        print(json.dumps(rows[-1]), file=sys.stderr)
    print(json.dumps({"benchmark": "memory_estimates", "graph": args.graph,
                      "nodes": len(graph.nodes), "tile": args.tile, "machine": platform.machine(),
                      "cpus": os.cpu_count(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
