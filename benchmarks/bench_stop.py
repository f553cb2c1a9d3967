"""How long `localize` takes to exit after Ctrl-C (issue #23: a run stops within about a second).

A quick `sim export` is made in a temporary folder; `localize` runs on it with the given options (by
default the costliest search a sensor model may ask: the octree, k = 64, a 5 m radius), and SIGINT is
sent ``--after`` seconds after its first iteration is written. Prints, per repeat, the seconds from the
signal to the exit and the exit status, then their median.

    .venv/bin/python benchmarks/bench_stop.py [--repeats 3] [--after 3] [-- LOCALIZE OPTIONS ...]
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = [sys.executable, "-m", "rgbd_mcl"]
COSTLIEST = ["--index", "octree", "--sensor", "k=64,radius=5"]


def first_iteration(out: Path, proc: subprocess.Popen[bytes], limit_s: float = 300.0) -> None:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline and proc.poll() is None:
        if any(p.stat().st_size > 0 for p in out.glob("*/iterations.jsonl")):
            return
        time.sleep(0.05)
    raise SystemExit(f"bench_stop: localize wrote no iteration within {limit_s:.0f} s")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--after", type=float, default=3.0, help="seconds after the first iteration (default 3)")
    p.add_argument("options", nargs="*", help="localize options (default: " + " ".join(COSTLIEST) + ")")
    args = p.parse_args()
    options = args.options or COSTLIEST
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "rec"
        subprocess.run([*CLI, "sim", "export", str(rec), "--route", "quick", "-q"], check=True)
        stops = []
        for k in range(args.repeats):
            out = Path(tmp) / f"runs{k}"
            proc = subprocess.Popen([*CLI, "localize", str(rec), "--map", str(rec / "map.ply"), "--base-to-camera",
                                     str(rec / "base_to_camera.txt"), "--no-plots", "-q", "--out", str(out), *options],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            first_iteration(out, proc)
            time.sleep(args.after)
            t0 = time.monotonic()
            proc.send_signal(signal.SIGINT)
            code = proc.wait()
            stops.append(time.monotonic() - t0)
            print(f"localize {' '.join(options)}: SIGINT {args.after:g} s after the first iteration, exited "
                  f"{stops[-1]:.2f} s later with status {code}", flush=True)
    print(f"median {statistics.median(stops):.2f} s over {len(stops)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
