"""The paper's thread-scaling experiment (sec. V, Fig. 8) on the simulated apartment: a thin wrapper of
``rgbd-mcl bench threads`` (rgbd_mcl.studies.scaling.thread_scaling), for running it next to the other benchmarks.

    .venv/bin/python benchmarks/bench_threads.py --iterations 200 [--index grid] [--threads 1,2,3,4]
    .venv/bin/python benchmarks/bench_threads.py realtime --rate 30,100
"""

from __future__ import annotations

import sys

from rgbd_mcl.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    command = argv.pop(0) if argv and argv[0] in ("threads", "realtime") else "threads"
    sys.exit(main(["bench", command, *argv]))
