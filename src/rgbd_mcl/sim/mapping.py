"""The apartment's map, built by rendering the mapping route, and its on-disk cache.

Frames are rendered on a few threads (the kernel releases the GIL) and folded into the map in route
order, each with its own random stream keyed by (seed, frame index), so the map does not depend on the
thread count. The cache is a plain .npz (no pickle) named by a hash of everything the map depends on.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import zipfile
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple, TypeVar

import numpy as np

from rgbd_mcl._cache import cache_root
from rgbd_mcl._files import replacing
from rgbd_mcl._types import F64
from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.errors import RgbdMclError
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.map.building import build_map
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim.apartment import SCENE_VERSION, build_apartment
from rgbd_mcl.sim.camera import RGBDCamera
from rgbd_mcl.sim.route import Route, mapping_route
from rgbd_mcl.sim.scene import Scene

#: Bump when map building changes in a way the parameters below do not capture.
MAP_VERSION = 1
#: Random stream of mapping frames, apart from those of datasets (stream 0) with the same seed.
MAPPING_STREAM = 1

T = TypeVar("T")
R = TypeVar("R")


class MapConfig(NamedTuple):
    """How the apartment map is built: voxel edge (m), render stride (4: 160x120 frames), readings kept
    up to ``max_depth`` (m; far readings are the noisiest), keyframe spacing on the mapping route, and
    voxels kept only when hit ``min_count`` times (drops stray noisy readings; 1 keeps all)."""

    voxel: float = 0.02
    stride: int = 4
    max_depth: float = 2.5
    min_distance: float = 0.25
    min_angle_deg: float = 20.0
    min_count: int = 2
    seed: int = 0


DEFAULT_MAP_CONFIG = MapConfig()


def default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


def ordered_map(
    fn: Callable[[T], R], items: Iterable[T], workers: int, ahead: int | None = None
) -> Iterator[R]:
    """``map(fn, items)`` on ``workers`` threads, yielding in order with at most ``ahead`` results
    in flight, so memory stays bounded however long ``items`` is."""
    if workers <= 1:
        yield from map(fn, items)
        return
    ahead = ahead or 2 * workers
    it = iter(items)
    with ThreadPoolExecutor(workers) as pool:
        futures: deque[Future[R]] = deque(pool.submit(fn, x) for _, x in zip(range(ahead), it))
        while futures:
            result = futures.popleft().result()
            for x in it:
                futures.append(pool.submit(fn, x))
                break
            yield result


def render_frames(
    camera: RGBDCamera,
    poses: F64,
    seed: int,
    stride: int = 1,
    indices: Iterable[int] | None = None,
    timestamps: F64 | None = None,
    workers: int | None = None,
    stream: int = 0,
) -> Iterator[RGBDFrame]:
    """Frames at planar poses (n, 3), T_world_base; frame i's noise comes from the random stream
    (seed, stream, i), so it does not depend on which frames are rendered or on how many threads."""
    idx = list(range(len(poses))) if indices is None else [int(i) for i in indices]

    def one(i: int) -> RGBDFrame:
        t = float(timestamps[i]) if timestamps is not None else float(i)
        return camera.render(poses[i], np.random.default_rng([seed, stream, i]), stride=stride, timestamp=t)

    return ordered_map(one, idx, default_workers() if workers is None else workers)


def build_scene_map(
    scene: Scene,
    route: Route,
    config: MapConfig = DEFAULT_MAP_CONFIG,
    camera: RGBDCamera | None = None,
    workers: int | None = None,
    progress: bool = False,
) -> ColorPointMap:
    """Render the keyframes of ``route`` and build their voxel map."""
    camera = camera or RGBDCamera(scene)
    keys = route.keyframes(config.min_distance, np.deg2rad(config.min_angle_deg))
    frames: Iterable[RGBDFrame] = render_frames(
        camera, route.poses, config.seed, config.stride, keys, workers=workers, stream=MAPPING_STREAM
    )
    if progress:
        from tqdm import tqdm

        frames = tqdm(frames, total=len(keys), desc="mapping", unit="frame")
    T_world_camera = (matrix_from_planar(*route.poses[i]) @ camera.T_base_camera for i in keys)
    return build_map(
        frames,
        T_world_camera,
        camera.frame_intrinsics(config.stride),
        config.voxel,
        1,
        config.max_depth,
        config.min_count,
    )


def cache_key(config: MapConfig, camera: RGBDCamera) -> str:
    """A hash of everything the map depends on: versions, parameters, camera and sensor model."""
    desc = {
        "scene_version": SCENE_VERSION,
        "map_version": MAP_VERSION,
        "config": config._asdict(),
        "intrinsics": camera.intrinsics._asdict(),
        "T_base_camera": np.round(camera.T_base_camera, 9).tolist(),
        "sensor": {k: float(v) for k, v in vars(camera.noise).items()},
    }
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:16]


def _load(path: Path) -> ColorPointMap | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            return ColorPointMap(data["xyz"], data["hsv"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, RgbdMclError):
        return None  # missing or damaged: rebuild


def _save(path: Path, point_map: ColorPointMap) -> None:
    with replacing(path) as tmp, open(tmp, "wb") as f:  # a concurrent reader never sees half a file
        np.savez(f, xyz=point_map.xyz, hsv=point_map.hsv)


class CachedMap(NamedTuple):
    point_map: ColorPointMap
    path: Path | None
    from_cache: bool


def apartment_map_cached(
    config: MapConfig = DEFAULT_MAP_CONFIG,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
    progress: bool = False,
    workers: int | None = None,
) -> CachedMap:
    """The apartment map for ``config`` (scene seed = config.seed), from the cache when present."""
    scene = build_apartment(config.seed)
    camera = RGBDCamera(scene)
    path = None
    if use_cache:
        path = Path(cache_dir) if cache_dir is not None else cache_root()
        path = path / f"apartment-{cache_key(config, camera)}.npz"
        cached = _load(path) if path.exists() else None
        if cached is not None:
            return CachedMap(cached, path, True)
    point_map = build_scene_map(scene, mapping_route(scene), config, camera, workers, progress)
    if path is not None:
        try:
            _save(path, point_map)
        except OSError as e:  # only the cache is lost: the map itself is built
            why = f"{path.parent} is a file, not a folder" if path.parent.is_file() else e.strerror or e
            warnings.warn(f"cannot write the map cache {path}: {why}; the run goes on without it", stacklevel=2)
            path = None
    return CachedMap(point_map, path, False)


def apartment_map(
    voxel: float = 0.02,
    cache_dir: str | Path | None = None,
    *,
    seed: int = 0,
    use_cache: bool = True,
    progress: bool = False,
) -> ColorPointMap:
    """The built-in apartment's coloured map at ``voxel`` metres, built from the mapping route on first
    use and cached as .npz in ``cache_dir`` (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)."""
    config = MapConfig(voxel=voxel, seed=seed)
    return apartment_map_cached(config, cache_dir, use_cache, progress).point_map
