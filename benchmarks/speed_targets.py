"""The project's speed targets (issues #6, #15 and #22), judged on the records of ``rgbd-mcl bench threads``.

    .venv/bin/rgbd-mcl bench threads --out results/threads
    .venv/bin/python benchmarks/speed_targets.py results/threads/threads.json

They are the project's goals, not a user's, so they live here and not in the command's output.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

BASELINE = "scipy-baseline"
TWO_PROCESS = "two-process"
#: The indexes that trade exactness for speed (rgbd_mcl.map.lookup, rgbd_mcl.map.field).
APPROXIMATE = ("lookup", "field")


class Target(NamedTuple):
    """One of issue #6's speed targets, judged on the records that apply to it."""

    name: str
    met: bool | None  # None: no record of this run applies
    measured: str


def speed_targets(records: Sequence[dict[str, Any]], cores: int) -> list[Target]:
    """The targets of the paper-style study (200 particles x 500 points on 2 threads, the scipy ratio, pool
    scaling, threads above the cores, the 10,000-particle moonshot), judged on median ms per iteration.
    A target no record applies to comes back with ``met`` None."""
    ours = [r for r in records if r["strategy"] not in (BASELINE, TWO_PROCESS)]

    def cells(index: str | None = None, particles: int | None = None, threads: int | None = None,
              strategy: str | None = None) -> list[dict[str, Any]]:
        return [r for r in ours if (index is None or r["index"] == index)
                and (particles is None or r["particles"] == particles)
                and (threads is None or r["threads"] == threads)
                and (strategy is None or r["strategy"] == strategy) and r["points"] == 500]

    def fastest(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
        return min(rows, key=lambda r: r["median_ms"]) if rows else None

    def approximate(particles: int) -> list[dict[str, Any]]:
        return [r for index in APPROXIMATE for r in cells(index, particles, 2)]

    out = []
    for what, rows, limit in (("exact (grid)", cells("grid", 200, 2), 4.0),
                              ("approximate (lookup, field)", approximate(200), 1.0),
                              ("approximate (field)", cells("field", 200, 2), 0.5)):
        best = fastest(rows)
        out.append(Target(f"{what}, 200 x 500, 2 threads <= {limit:g} ms", None if best is None else
                          best["median_ms"] <= limit, "-" if best is None else
                          f"{best['median_ms']:.2f} ms ({best['index']}, {best['strategy']})"))
    ratios = [r for r in cells(particles=200) if "vs_baseline" in r]
    by_t: dict[tuple[str, int], float] = {}  # the fastest strategy's ratio per index and T
    for r in ratios:
        key = (r["index"], r["threads"])
        by_t[key] = max(by_t.get(key, 0.0), r["vs_baseline"])
    out.append(Target(">= 20x the scipy baseline at the same T (200 x 500)", None if not by_t else
                      min(by_t.values()) >= 20.0,
                      ", ".join(f"{i} T={t}: {v:.1f}x" for (i, t), v in sorted(by_t.items()))))
    exact2 = by_t.get(("grid", 2))
    out.append(Target(">= 60x the scipy baseline, exact (grid), T = 2 (200 x 500)", None if exact2 is None else
                      exact2 >= 60.0, "-" if exact2 is None else f"{exact2:.1f}x"))
    pool2 = cells(threads=2, strategy="pool")
    out.append(Target("pool speed-up at T = 2 >= 1.85x", None if not pool2 else
                      all(r["speedup"] >= 1.85 for r in pool2),
                      ", ".join(f"{r['index']} N={r['particles']}: {r['speedup']:.2f}x" for r in pool2)))
    shares = [r for r in pool2 if "ceiling_fraction" in r]
    out.append(Target("pool speed-up at T = 2 >= 90 % of the two-process ceiling (200 and 10,000)",
                      None if not shares else all(r["ceiling_fraction"] >= 0.9 for r in shares),
                      ", ".join(f"{r['index']} N={r['particles']}: {100 * r['ceiling_fraction']:.0f} %"
                                for r in shares) or "-"))
    costs: list[str] = []
    met_above: list[bool] = []
    for r in cells(strategy="pool"):
        at_cores = cells(r["index"], r["particles"], cores, "pool")
        if r["threads"] > cores and at_cores:
            cost = r["median_ms"] / at_cores[0]["median_ms"] - 1.0
            met_above.append(cost <= 0.05)
            costs.append(f"T={r['threads']}: {cost * 100:+.1f} %")
    out.append(Target(f"pool above {cores} cores costs <= 5 %", all(met_above) if met_above else None,
                      ", ".join(costs) or "-"))
    moon = fastest(approximate(10_000))
    for hz in (30, 60):
        out.append(Target(f"approximate, 10,000 x 500, 2 threads >= {hz} Hz", None if moon is None else
                          moon["median_ms"] <= 1000 / hz, "-" if moon is None else
                          f"{1000 / moon['median_ms']:.1f} Hz ({moon['median_ms']:.1f} ms, {moon['index']}, "
                          f"{moon['strategy']})"))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("records", type=Path, help="threads.json written by rgbd-mcl bench threads")
    parser.add_argument("--cores", type=int, default=len(os.sched_getaffinity(0)),
                        help="cores of the machine that measured them (default: this one's)")
    args = parser.parse_args(argv)
    records = json.loads(args.records.read_text(encoding="utf-8"))
    for target in speed_targets(records, args.cores):
        state = "no record" if target.met is None else ("met    " if target.met else "NOT met")
        print(f"target {state}  {target.name}: {target.measured}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
