"""Maps the size of a building: read, index, cached start and query time, and memory, over map sizes.

The map is `rgbd-mcl sim building` (the apartment repeated over storeys, ~10^7 points at its default 5 x 4);
a map of n points is its first n (unit by unit, so the density is the apartment's at every size). Each
size runs in fresh processes:

- **build**: read the PLY and write its points' cache entry (timed together, as a first `localize` does),
  build the exact grid, then write the grid's entry (not in the table);
  resident memory after the build beyond what the points themselves take (xyz + hsv float32, 24 B), and
  the peak of reading and of building (the figures behind the readers' and the index's memory limits);
- **cached start**: another process maps the cached points and grid back (`read_map_cached`,
  `index_cached`): the seconds until the index answers, and the resident memory after 20,000 queries;
- **query**: `find` (R = 8 cm, k = 20) for 20,000 points near the map's surfaces, median of 5 passes, ns
  per query, in the cached process: near one place, as a frame's points are, and spread over the map.

Compiled kernels are loaded on a tiny map first in each process: their load is the same at every size.

With ``--localize``, `localize` then runs a `sim export` recording (the quick route) in the largest map and
in the apartment alone, and prints their ATE and start-up.

    .venv/bin/python benchmarks/bench_map_scale.py [--sizes 1e5,3e5,1e6,3e6,1e7] [--localize]
        [--json scale.json] [--plot scale.png]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD_BUILD = """
import json, sys, time
sys.path.insert(0, sys.argv[3])
from bench_map_scale import resident, reset_peak, peak, warm_up
from rgbd_mcl.map.disk_cache import index_cached, read_map_cached
from rgbd_mcl.map.index import build_index

warm_up()
reset_peak()
base = resident()
t0 = time.perf_counter(); m = read_map_cached(sys.argv[1], min_points=0); t1 = time.perf_counter()
read_peak, after_read = peak() - base, resident()
reset_peak()
idx = build_index("grid", m, 0.08); t2 = time.perf_counter()
build_peak, after_build = peak() - after_read, resident()
index_cached("grid", m, 0.08, min_points=0); t3 = time.perf_counter()
print(json.dumps({"points": len(m), "read_s": t1 - t0, "build_s": t2 - t1, "cache_write_s": t3 - t2,
                  "read_peak_bytes": read_peak, "build_peak_bytes": build_peak,
                  "index_resident_bytes": after_build - after_read, "index_nbytes": idx.nbytes,
                  "mode": idx.mode, "cell": idx.cell}))
"""

CHILD_START = """
import json, sys, time
sys.path.insert(0, sys.argv[3])
from bench_map_scale import resident, warm_up, queries
import numpy as np
from rgbd_mcl.map.disk_cache import index_cached, read_map_cached
t0 = time.perf_counter(); warm_up(); t1 = time.perf_counter()
base = resident()
m = read_map_cached(sys.argv[1], min_points=0)
idx = index_cached("grid", m, 0.08, min_points=0); t2 = time.perf_counter()
assert isinstance(idx.kernel_arrays().xyz.base, np.memmap), "not from the cache"
row = {"kernels_s": t1 - t0, "start_s": t2 - t1}
for name, q in queries(m).items():
    times = []
    for _ in range(5):
        s = time.perf_counter(); nb = idx.find(q); times.append(time.perf_counter() - s)
    row[f"{name}_query_ns"] = float(np.median(times)) / len(q) * 1e9
    row[f"{name}_neighbours"] = float(nb.counts.mean())
row["resident_after_queries_bytes"] = resident() - base
print(json.dumps(row))
"""


def warm_up() -> None:
    """Load the compiled kernels (the same for every map size) on a map of a thousand points."""
    import numpy as np

    from rgbd_mcl.map.index import build_index
    from rgbd_mcl.map.point_map import ColorPointMap

    rng = np.random.default_rng(0)
    tiny = ColorPointMap.from_rgb(rng.uniform(0, 1, (1000, 3)), rng.random((1000, 3)))
    build_index("grid", tiny, 0.08).find(tiny.xyz[:10])


def queries(point_map: object, n: int = 20_000) -> dict[str, object]:
    """``local``: near the surfaces within 1.5 m of one place of the first 10^5 points (in every map), as one
    frame's points are; ``spread``: near surfaces anywhere in the map (each query elsewhere: memory-bound)."""
    import numpy as np

    rng = np.random.default_rng(0)
    xyz = point_map.xyz  # type: ignore[attr-defined]
    first = np.asarray(xyz[:100_000])
    near = first[np.linalg.norm(first - first.mean(axis=0), axis=1) < 1.5]
    noise = rng.normal(0, 0.01, (n, 3))
    return {"local": (near[rng.integers(0, len(near), n)] + noise).astype(np.float32),
            "spread": (np.asarray(xyz[rng.integers(0, len(xyz), n)]) + noise).astype(np.float32)}


def resident() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def peak() -> int:
    with open("/proc/self/status") as f:
        line = next(x for x in f if x.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024


def reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:  # 5: reset the peak resident set (Linux >= 4.0)
        f.write("5")


def child(script: str, *args: str, env: dict[str, str]) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-c", script, *args, str(Path(__file__).parent)], check=True,
                         capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def write_maps(folder: Path, sizes: list[int]) -> dict[int, Path]:
    from rgbd_mcl.map.io import write_map
    from rgbd_mcl.map.point_map import ColorPointMap
    from rgbd_mcl.sim.building import building_map
    from rgbd_mcl.sim.mapping import apartment_map

    unit = apartment_map()
    units = -(-max(sizes) // len(unit))
    floors = max(1, round(units ** 0.5))
    building = building_map(unit, floors, -(-units // floors))
    paths = {}
    for n in sizes:
        paths[n] = folder / f"map-{n}.ply"
        write_map(paths[n], ColorPointMap(building.xyz[:n], building.hsv[:n]))
    return paths


def localize_figures(folder: Path, big_map: Path, env: dict[str, str]) -> list[dict[str, object]]:
    cli = [str(Path(sys.executable).with_name("rgbd-mcl"))]
    rec = folder / "recording"
    subprocess.run([*cli, "sim", "export", str(rec), "-q"], check=True, env=env, capture_output=True)
    rows = []
    # the first run (discarded) compiles what a cold kernel cache lacks
    # the large map twice: its first localize reads the PLY (the children above cached other read options)
    for name, map_path in (("warm-up", rec / "map.ply"), ("apartment", rec / "map.ply"),
                           (f"{big_map.stem}, first run", big_map), (f"{big_map.stem}, cached", big_map)):
        t0 = time.perf_counter()
        subprocess.run([*cli, "localize", str(rec), "--map", str(map_path), "--odometry", str(rec / "odometry.txt"),
                        "--base-to-camera", str(rec / "base_to_camera.txt"), "--out", str(folder / "runs" / name), "-q",
                        "--no-plots"], check=True, env=env, capture_output=True)
        wall = time.perf_counter() - t0
        summary = json.loads((folder / "runs" / name / "latest" / "summary.json").read_text())
        if name == "warm-up":
            continue
        rows.append({"map": name, "ate_cm": 100 * summary["ate_rmse_m"], "index_s": summary["index"]["build_s"],
                     "wall_s": wall, "frames_per_s": summary["frames_per_s"],
                     "iteration_ms": summary["iteration_ms_median"]})
    return rows


def plot(rows: list[dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["points"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    axes[0].plot(n, [r["read_s"] + r["build_s"] for r in rows], "o-", label="read (and cache) + build grid")
    axes[0].plot(n, [r["start_s"] for r in rows], "s-", label="start from the cache")
    axes[0].axhline(2.0, color="grey", ls=":", label="goal: 2 s")
    axes[0].set(ylabel="seconds", title="start-up")
    axes[1].plot(n, [r["index_resident_bytes"] / r["points"] for r in rows], "o-", label="after building")
    axes[1].plot(n, [r["resident_after_queries_bytes"] / r["points"] - 24 for r in rows], "s-",
                 label="cached, after queries")
    axes[1].axhline(64, color="grey", ls=":", label="goal: 64 B")
    axes[1].set(ylabel="bytes per point beyond the points", title="resident memory")
    axes[2].plot(n, [r["local_query_ns"] for r in rows], "o-", label="one place (a frame's points)")
    axes[2].plot(n, [r["spread_query_ns"] for r in rows], "s-", label="spread over the map")
    axes[2].set(ylabel="ns per query (R 8 cm, k 20)", title="find", ylim=(0, None))
    for ax in axes:
        ax.set(xscale="log", xlabel="map points")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="1e5,3e5,1e6,3e6,1e7", help="map sizes in points, comma-separated")
    p.add_argument("--localize", action="store_true", help="also localize a sim export recording in the largest map")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--plot", type=Path, default=None, help="PNG of the curves")
    args = p.parse_args()
    sizes = sorted(int(float(s)) for s in args.sizes.split(","))
    with tempfile.TemporaryDirectory(prefix="bench-map-scale-") as tmp:
        folder = Path(tmp)
        from rgbd_mcl._cache import cache_root, kernel_source_hash

        # maps cached in a folder of the benchmark's own; compiled kernels from the user's warm cache
        env = {**os.environ, "RGBD_MCL_CACHE": str(folder / "cache"), "NUMBA_CACHE_DIR": os.environ.get(
            "NUMBA_CACHE_DIR", str(cache_root() / "numba" / kernel_source_hash()))}
        paths = write_maps(folder, sizes)
        rows = []
        print(f"{'points':>11} {'read+cache s':>12} {'grid s':>7} {'cached start s':>14} {'B/pt built':>10} "
              f"{'B/pt cached':>11} {'read peak B/pt':>14} {'build peak B/pt':>15} {'ns/query local':>14} "
              f"{'spread':>7}  cell")
        for n in sizes:
            row = {**child(CHILD_BUILD, str(paths[n]), "build", env=env),
                   **child(CHILD_START, str(paths[n]), "start", env=env)}
            rows.append(row)
            pts = row["points"]
            print(f"{pts:11,} {row['read_s']:12.2f} {row['build_s']:7.2f} {row['start_s']:14.2f} "
                  f"{row['index_resident_bytes'] / pts:10.1f} {row['resident_after_queries_bytes'] / pts - 24:11.1f} "
                  f"{row['read_peak_bytes'] / pts:14.0f} {row['build_peak_bytes'] / pts:15.0f} "
                  f"{row['local_query_ns']:14.0f} {row['spread_query_ns']:7.0f}  {row['cell']} m {row['mode']}",
                  flush=True)
        result: dict[str, object] = {"rows": rows}
        if args.localize:
            result["localize"] = localize_figures(folder, paths[max(sizes)], env)
            for r in result["localize"]:  # type: ignore[attr-defined]
                print(f"localize in {r['map']}: ATE {r['ate_cm']:.2f} cm, index {r['index_s']:.2f} s, "
                      f"{r['iteration_ms']:.1f} ms per iteration, whole command {r['wall_s']:.1f} s, "
                      f"{r['frames_per_s']:.1f} frames/s")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    if args.plot:
        plot(rows, args.plot)


if __name__ == "__main__":
    main()
