"""A scene the camera simulator can ray-cast fast: axis-aligned boxes, vertical cylinders and a floor.

World frame: z up, metres, floor at z = 0. Every surface carries a procedural material (two colours mixed
by a pattern evaluated in world coordinates), so a surface looks the same from every viewpoint and its
colour varies over it. The scene also knows its rooms, its free floor and one pair of rooms that a 2D
laser cannot tell apart (``symmetric_rooms``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from functools import cached_property
from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64, I64, Bool
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.map.free_space import FreeSpace


class Pattern(IntEnum):
    """How a material mixes its two colours. Texture coordinates (s, t) are world coordinates on the face:
    (y, z) on x-facing faces, (x, z) on y-facing faces, (x, y) on tops and the floor, (arc, z) on
    cylinder sides; ``period`` is in metres."""

    SOLID = 0  #: colour a only
    STRIPES = 1  #: bands across s (vertical stripes on walls)
    BANDS = 2  #: bands across t (horizontal stripes on walls)
    CHECKER = 3
    NOISE = 4  #: seeded smooth value noise between a and b


class Material(NamedTuple):
    """Colours are RGB floats in [0, 1]."""

    color_a: tuple[float, float, float]
    color_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pattern: Pattern = Pattern.SOLID
    period: float = 1.0
    seed: int = 0


class Room(NamedTuple):
    """A room's cell on the wall centre lines: ``lo`` and ``hi`` (x, y) corners, metres."""

    name: str
    lo: tuple[float, float]
    hi: tuple[float, float]

    def contains(self, xy: F64) -> Bool:
        xy = np.atleast_2d(np.asarray(xy, float))
        return (
            (xy[:, 0] >= self.lo[0])
            & (xy[:, 0] < self.hi[0])
            & (xy[:, 1] >= self.lo[1])
            & (xy[:, 1] < self.hi[1])
        )

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.lo[0] + self.hi[0]), 0.5 * (self.lo[1] + self.hi[1]))


class SymmetricRooms(NamedTuple):
    """Two rooms with the same 2D floor plan (walls, doors and furniture footprints) but different 3D
    shapes and colours. ``T_second_first`` (4, 4) maps points of the first room onto the second, so a
    pose ``T_world_base`` in the first room has its look-alike ``T_second_first @ T_world_base``."""

    first: str
    second: str
    T_second_first: F64

    def twin_pose(self, pose: F64) -> F64:
        """Planar poses (n, 3) or (3,) x, y, yaw in the first room mapped to the second."""
        pose = np.asarray(pose, float)
        T = self.T_second_first
        xy = pose[..., :2] @ T[:2, :2].T + T[:2, 3]
        yaw = pose[..., 2] + np.arctan2(T[1, 0], T[0, 0])
        return np.concatenate([xy, np.asarray(yaw)[..., None]], axis=-1)


class Packed(NamedTuple):
    """Contiguous arrays for the render kernels, plus a uniform 2D grid over the primitives' footprints
    (CSR: the primitives overlapping cell ``iy * nx + ix`` are ``cell_items[cell_start[c]:cell_start[c+1]]``;
    boxes are 0..nb-1, cylinders nb..)."""

    box_lo: F64
    box_hi: F64
    box_mat: I64
    cyl: F64
    cyl_mat: I64
    room_rect: F64
    room_mat: I64
    floor_mat: int
    mat_a: F64
    mat_b: F64
    mat_pattern: I64
    mat_period: F64
    mat_seed: I64
    grid_origin: F64
    grid_cell: float
    grid_nx: int
    grid_ny: int
    cell_start: I64
    cell_items: I64


@dataclass(frozen=True, eq=False)
class Scene:
    """Boxes ``box_lo``/``box_hi`` (nb, 3), cylinders (nc, 5) as (cx, cy, radius, z0, z1), each with a
    material index and a label ("room/item"); rooms with a floor material each."""

    box_lo: F64
    box_hi: F64
    box_material: I64
    box_labels: tuple[str, ...]
    cylinders: F64
    cylinder_material: I64
    cylinder_labels: tuple[str, ...]
    materials: tuple[Material, ...]
    rooms: tuple[Room, ...]
    room_floor_material: I64
    floor_material: int
    symmetric_rooms: SymmetricRooms
    seed: int = 0
    grid_cell: float = field(default=0.25)

    @property
    def n_primitives(self) -> int:
        return int(len(self.box_lo) + len(self.cylinders))

    @property
    def bounds(self) -> tuple[F64, F64]:
        """(min xyz, max xyz) of all primitives."""
        lo = np.vstack(
            [self.box_lo, np.c_[self.cylinders[:, :2] - self.cylinders[:, 2:3], self.cylinders[:, 3]]]
        )
        hi = np.vstack(
            [self.box_hi, np.c_[self.cylinders[:, :2] + self.cylinders[:, 2:3], self.cylinders[:, 4]]]
        )
        return lo.min(axis=0), hi.max(axis=0)

    def room(self, name: str) -> Room:
        for room in self.rooms:
            if room.name == name:
                return room
        raise KeyError(f"room: expected one of {[r.name for r in self.rooms]}, got {name!r}")

    def room_at(self, xy: F64) -> list[str | None]:
        """The room name (or None) at each (x, y) row of ``xy`` (n, 2)."""
        xy = np.atleast_2d(np.asarray(xy, float))
        names: list[str | None] = [None] * len(xy)
        for room in self.rooms:
            for i in np.nonzero(room.contains(xy))[0]:
                names[i] = room.name
        return names

    def distance_to_surface(self, xyz: F64) -> F64:
        """Distance (m,) metres from each point (m, 3) to the nearest surface (box, cylinder or floor):
        the ground truth a built map is checked against."""
        p = np.atleast_2d(np.asarray(xyz, float))
        if len(p) > 8192:
            return np.concatenate(
                [self.distance_to_surface(c) for c in np.array_split(p, -(-len(p) // 8192))]
            )
        best = np.abs(p[:, 2])
        lo, hi = self.box_lo[None], self.box_hi[None]
        outside = np.linalg.norm(np.maximum(np.maximum(lo - p[:, None], p[:, None] - hi), 0.0), axis=2)
        inside = np.minimum(p[:, None] - lo, hi - p[:, None]).min(axis=2)
        best = np.minimum(best, np.where(inside > 0, inside, outside).min(axis=1, initial=np.inf))
        c = self.cylinders[None]
        radial = np.hypot(p[:, None, 0] - c[..., 0], p[:, None, 1] - c[..., 1]) - c[..., 2]
        dz = np.maximum(c[..., 3] - p[:, None, 2], p[:, None, 2] - c[..., 4])
        out_c = np.hypot(np.maximum(radial, 0.0), np.maximum(dz, 0.0))
        in_c = np.minimum(-radial, -dz)
        return np.asarray(
            np.minimum(best, np.where(in_c > 0, in_c, out_c).min(axis=1, initial=np.inf)), float
        )

    def footprints(self, z_range: tuple[float, float] = (0.0, np.inf)) -> F64:
        """xy rectangles (k, 4) as (x0, y0, x1, y1) of every primitive that reaches into ``z_range``;
        cylinders give their bounding squares. This is what a planar sensor in that height band sees."""
        zlo, zhi = z_range
        b = (self.box_hi[:, 2] > zlo) & (self.box_lo[:, 2] < zhi)
        rects = [np.c_[self.box_lo[b, :2], self.box_hi[b, :2]]]
        c = self.cylinders[(self.cylinders[:, 4] > zlo) & (self.cylinders[:, 3] < zhi)]
        rects.append(np.c_[c[:, :2] - c[:, 2:3], c[:, :2] + c[:, 2:3]])
        return np.vstack(rects)

    def is_free(self, xy: F64, clearance: float = 0.0, z_range: tuple[float, float] = (0.0, 2.0)) -> Bool:
        """Whether a robot of radius ``clearance`` centred at each (x, y) of ``xy`` (n, 2) stands inside a
        room and touches no primitive reaching into ``z_range``."""
        xy = np.atleast_2d(np.asarray(xy, float))
        if len(xy) > 4096:
            return np.concatenate(
                [self.is_free(c, clearance, z_range) for c in np.array_split(xy, -(-len(xy) // 4096))]
            )
        free = np.zeros(len(xy), bool)
        for room in self.rooms:
            free |= room.contains(xy)
        b = (self.box_hi[:, 2] > z_range[0]) & (self.box_lo[:, 2] < z_range[1])
        lo, hi = self.box_lo[b, :2], self.box_hi[b, :2]
        # squared distance from each point to each rectangle, zero inside it
        dx = np.maximum(np.maximum(lo[None, :, 0] - xy[:, None, 0], xy[:, None, 0] - hi[None, :, 0]), 0.0)
        dy = np.maximum(np.maximum(lo[None, :, 1] - xy[:, None, 1], xy[:, None, 1] - hi[None, :, 1]), 0.0)
        d2 = dx * dx + dy * dy
        free &= ~np.any((d2 < clearance * clearance) | (d2 == 0.0), axis=1)
        c = self.cylinders[(self.cylinders[:, 4] > z_range[0]) & (self.cylinders[:, 3] < z_range[1])]
        d = np.hypot(xy[:, None, 0] - c[None, :, 0], xy[:, None, 1] - c[None, :, 1]) - c[None, :, 2]
        free &= ~np.any(d <= clearance, axis=1)
        return free

    def free_space(self, resolution: float = 0.05, robot_radius: float = 0.0) -> FreeSpace:
        """Ground-truth free floor as a FreeSpace grid: cells whose centre is free for ``robot_radius``."""
        lo, hi = self.bounds
        nx = int(np.ceil((hi[0] - lo[0]) / resolution))
        ny = int(np.ceil((hi[1] - lo[1]) / resolution))
        origin = lo[:2].astype(float)
        gx, gy = np.meshgrid(
            origin[0] + (np.arange(nx) + 0.5) * resolution, origin[1] + (np.arange(ny) + 0.5) * resolution
        )
        xy = np.c_[gx.ravel(), gy.ravel()]
        free = self.is_free(xy, robot_radius)
        return FreeSpace(free.reshape(ny, nx), origin, resolution)

    @cached_property
    def packed(self) -> Packed:
        """Kernel arrays, built once per scene."""
        mats = self.materials
        lo, hi = self.bounds
        cell = self.grid_cell
        origin = lo[:2] - cell
        nx = int(np.ceil((hi[0] - origin[0]) / cell)) + 1
        ny = int(np.ceil((hi[1] - origin[1]) / cell)) + 1
        rects = np.vstack(
            [
                np.c_[self.box_lo[:, :2], self.box_hi[:, :2]],
                np.c_[
                    self.cylinders[:, :2] - self.cylinders[:, 2:3],
                    self.cylinders[:, :2] + self.cylinders[:, 2:3],
                ],
            ]
        )
        # a primitive goes into every cell its footprint (grown by a hair) overlaps, so no ray misses it
        c0 = np.floor((rects[:, :2] - 1e-6 - origin) / cell).astype(np.int64)
        c1 = np.floor((rects[:, 2:] + 1e-6 - origin) / cell).astype(np.int64)
        c0, c1 = np.clip(c0, 0, [nx - 1, ny - 1]), np.clip(c1, 0, [nx - 1, ny - 1])
        cells, items = [], []
        for p in range(len(rects)):
            ix, iy = np.meshgrid(np.arange(c0[p, 0], c1[p, 0] + 1), np.arange(c0[p, 1], c1[p, 1] + 1))
            cells.append((iy * nx + ix).ravel())
            items.append(np.full(ix.size, p))
        cells_a = np.concatenate(cells)
        items_a = np.concatenate(items)
        order = np.lexsort((items_a, cells_a))
        cell_start = np.zeros(nx * ny + 1, np.int64)
        np.cumsum(np.bincount(cells_a, minlength=nx * ny), out=cell_start[1:])
        return Packed(
            box_lo=np.ascontiguousarray(self.box_lo, np.float64),
            box_hi=np.ascontiguousarray(self.box_hi, np.float64),
            box_mat=np.ascontiguousarray(self.box_material, np.int64),
            cyl=np.ascontiguousarray(self.cylinders, np.float64).reshape(-1, 5),
            cyl_mat=np.ascontiguousarray(self.cylinder_material, np.int64),
            room_rect=np.array([[*r.lo, *r.hi] for r in self.rooms], np.float64).reshape(-1, 4),
            room_mat=np.ascontiguousarray(self.room_floor_material, np.int64),
            floor_mat=int(self.floor_material),
            mat_a=np.array([m.color_a for m in mats], np.float64),
            mat_b=np.array([m.color_b for m in mats], np.float64),
            mat_pattern=np.array([int(m.pattern) for m in mats], np.int64),
            mat_period=np.array([m.period for m in mats], np.float64),
            mat_seed=np.array([m.seed for m in mats], np.int64),
            grid_origin=np.ascontiguousarray(origin, np.float64),
            grid_cell=float(cell),
            grid_nx=nx,
            grid_ny=ny,
            cell_start=cell_start,
            cell_items=np.ascontiguousarray(items_a[order], np.int64),
        )


class SceneBuilder:
    """Collects primitives and materials, then freezes them into a Scene."""

    def __init__(self) -> None:
        self.materials: list[Material] = []
        self._mat_ids: dict[Material, int] = {}
        self.boxes: list[tuple[tuple[float, ...], tuple[float, ...], int, str]] = []
        self.cylinders: list[tuple[tuple[float, ...], int, str]] = []
        self.rooms: list[tuple[Room, int]] = []

    def material(self, m: Material) -> int:
        if m not in self._mat_ids:
            self._mat_ids[m] = len(self.materials)
            self.materials.append(m)
        return self._mat_ids[m]

    def box(
        self, lo: tuple[float, float, float], hi: tuple[float, float, float], m: Material, label: str
    ) -> None:
        if not all(a < b for a, b in zip(lo, hi)):
            raise ValueError(f"box {label}: expected lo < hi, got {lo}, {hi}")
        self.boxes.append((tuple(lo), tuple(hi), self.material(m), label))

    def cylinder(self, cx: float, cy: float, r: float, z0: float, z1: float, m: Material, label: str) -> None:
        self.cylinders.append(((cx, cy, r, z0, z1), self.material(m), label))

    def room(self, room: Room, floor: Material) -> None:
        self.rooms.append((room, self.material(floor)))

    def build(self, floor: Material, symmetric: SymmetricRooms, seed: int) -> Scene:
        floor_id = self.material(floor)
        return Scene(
            box_lo=np.array([b[0] for b in self.boxes], np.float64).reshape(-1, 3),
            box_hi=np.array([b[1] for b in self.boxes], np.float64).reshape(-1, 3),
            box_material=np.array([b[2] for b in self.boxes], np.int64),
            box_labels=tuple(b[3] for b in self.boxes),
            cylinders=np.array([c[0] for c in self.cylinders], np.float64).reshape(-1, 5),
            cylinder_material=np.array([c[1] for c in self.cylinders], np.int64),
            cylinder_labels=tuple(c[2] for c in self.cylinders),
            materials=tuple(self.materials),
            rooms=tuple(r for r, _ in self.rooms),
            room_floor_material=np.array([m for _, m in self.rooms], np.int64),
            floor_material=floor_id,
            symmetric_rooms=symmetric,
            seed=seed,
        )


def translation(dx: float, dy: float, yaw: float = 0.0) -> F64:
    """A planar rigid transform (4, 4)."""
    return np.asarray(matrix_from_planar(dx, dy, yaw), float)
