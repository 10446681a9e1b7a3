"""How fast does `diffproxy render` answer Ctrl-C while it evaluates and while it encodes big maps?

Runs `render GRAPH --res RES` in a subprocess once per interruption point: during the graph
evaluation (SIGINT `--eval-delay` seconds after it starts) and after the k-th image file has begun
encoding, for every k. For each it records the seconds from SIGINT to the one-line answer on
stderr (`answered_s`) and to the process's exit (`exited_s`; the rest is torch's own teardown),
and whether the output folder and any staging folder are absent afterwards. Prints one JSON object.

    python benchmarks/interrupt_latency.py --res 2048                # a few minutes on 2 cores
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ANNOUNCE = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)   # a shell's background job starts with SIGINT ignored
import diffproxy.images as images, diffproxy.export as export
encode, maps = images.encode_png, export.Evaluator.maps
def announced_encode(*a, **k):
    print('encoding', flush=True); return encode(*a, **k)
def announced_maps(*a, **k):
    print('evaluating', flush=True); return maps(*a, **k)
images.encode_png, export.Evaluator.maps = announced_encode, announced_maps
from diffproxy import cli
sys.exit(cli.main(['render', sys.argv[1], '--res', sys.argv[2], '-o', sys.argv[3]]))
"""


def interrupt(graph: str, res: int, event: str, count: int, delay: float) -> dict:
    """SIGINT `delay` s after the `count`-th `event` line; the timings and what was left behind."""
    with tempfile.TemporaryDirectory(dir=ROOT / "out") as tmp:
        out = Path(tmp) / "render"
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
        proc = subprocess.Popen([sys.executable, "-c", ANNOUNCE, graph, str(res), str(out)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        seen = 0
        while seen < count:
            line = proc.stdout.readline()
            if not line:
                raise SystemExit(f"render ended before {count} × {event}: {proc.stderr.read()}")
            seen += line.strip() == event
        time.sleep(delay)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        ready, _, _ = select.select([proc.stderr], [], [], 120)
        answered = time.monotonic() - sent
        answer = proc.stderr.readline().strip() if ready else ""
        rc = proc.wait()
        exited = time.monotonic() - sent
        left = sorted(p.name for p in Path(tmp).iterdir())
    return {"point": f"{event} #{count} + {delay:g} s", "answered_s": round(answered, 3), "exited_s": round(exited, 3),
            "answer": answer, "returncode": rc, "left_behind": left}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graph", default="red_brick")
    ap.add_argument("--res", type=int, default=2048)
    ap.add_argument("--eval-delay", type=float, default=2.0, help="seconds into the evaluation (default 2)")
    ap.add_argument("--files", type=int, default=8, help="interrupt after each of the first N encodes (default 8)")
    args = ap.parse_args()
    (ROOT / "out").mkdir(exist_ok=True)
    points = [interrupt(args.graph, args.res, "evaluating", 1, args.eval_delay)]
    points += [interrupt(args.graph, args.res, "encoding", k, 0.2) for k in range(1, args.files + 1)]
    print(json.dumps({"graph": Path(args.graph).name, "res": args.res, "cpu_count": os.cpu_count(),
                      "max_answered_s": max(p["answered_s"] for p in points), "points": points}, indent=2))


if __name__ == "__main__":
    main()
