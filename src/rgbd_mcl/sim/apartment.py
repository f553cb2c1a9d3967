"""The built-in apartment: five rooms in about 10 m x 8 m, in the style of the RoCKiN @Home arena.

Floor plan (wall centre lines, metres; walls 0.1 m thick and 2.5 m high, doors 0.9-1.2 m wide)::

    y=8 +------------------------+------------------------+
        |  bedroom               |  living_room           |
        |  (twin of living_room) |  (bedroom moved +5 m)  |
    4.5 +-------------[door]-----+-------------[door]-----+
        |  hallway  |  dining_room       |  kitchen       |
        |    [door]=>                 [opening]           |
    y=0 +-----------+--------------------+----------------+
       x=0         x=3                  x=6.5            x=10

The bedroom and the living room share the floor plan exactly (walls, door, furniture footprints, up to a
5 m translation) so a 2D laser cannot tell them apart, but the furniture has other heights and shapes and
every colour differs: the ambiguity RGBD localization resolves. The seed changes colours, texture noise
and the placement of a few loose items (chairs), never the twin rooms' footprints or the routes' space.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.sim.scene import Material, Pattern, Room, Scene, SceneBuilder, SymmetricRooms, translation

#: Bump when the scene's geometry or materials change: it keys the map cache.
SCENE_VERSION = 1

WALL_HEIGHT = 2.5
HALF_WALL = 0.05
WIDTH, DEPTH = 10.0, 8.0

ROOMS = (
    Room("hallway", (0.0, 0.0), (3.0, 4.5)),
    Room("dining_room", (3.0, 0.0), (6.5, 4.5)),
    Room("kitchen", (6.5, 0.0), (10.0, 4.5)),
    Room("bedroom", (0.0, 4.5), (5.0, 8.0)),
    Room("living_room", (5.0, 4.5), (10.0, 8.0)),
)

#: Door openings as (axis of the wall line, line coordinate, from, to): ("x", 3.0, 2.6, 3.5) is a gap in
#: the wall x = 3 for y in [2.6, 3.5].
DOORS = (
    ("x", 3.0, 2.6, 3.5),  # hallway - dining room
    ("y", 4.5, 3.6, 4.5),  # dining room - bedroom
    ("y", 4.5, 8.6, 9.5),  # kitchen - living room (the bedroom door moved with the twin transform)
    ("x", 6.5, 1.5, 2.7),  # dining room - kitchen
)

TWIN_OFFSET = (5.0, 0.0)


def door_thresholds() -> F64:
    """Centres (k, 2) of the door openings, where a wheeled robot rides over a threshold."""
    return np.array([(line, 0.5 * (a + b)) if axis == "x" else (0.5 * (a + b), line) for axis, line, a, b in DOORS])


class _Palette:
    """Materials with a seeded colour jitter and texture seed, so each seed gives another-looking home."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng([seed, 0x5CE])

    def __call__(
        self,
        a: tuple[float, float, float],
        b: tuple[float, float, float] | None = None,
        pattern: Pattern = Pattern.SOLID,
        period: float = 1.0,
    ) -> Material:
        jitter = self.rng.uniform(-0.03, 0.03, 3)
        ca = tuple(float(x) for x in np.clip(np.asarray(a) + jitter, 0.0, 1.0))
        cb = tuple(float(x) for x in np.clip(np.asarray(b if b is not None else a) + jitter, 0.0, 1.0))
        return Material(ca, cb, pattern, period, int(self.rng.integers(0, 2**20)))  # type: ignore[arg-type]


def _spans(lo: float, hi: float, gaps: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """[lo, hi] minus the gaps."""
    out, start = [], lo
    for a, b in sorted(gaps):
        if b <= start or a >= hi:
            continue
        if a > start:
            out.append((start, a))
        start = max(start, b)
    if start < hi:
        out.append((start, hi))
    return out


def _room_walls(b: SceneBuilder, room: Room, m: Material) -> None:
    """The room's own half of each wall (its inner skin), cut at doors, so both faces of a wall can have
    their own room's colour."""
    (x0, y0), (x1, y1) = room.lo, room.hi
    h, top = HALF_WALL, WALL_HEIGHT
    sides = (
        ("y", y0, (y0, y0 + h)),
        ("y", y1, (y1 - h, y1)),
        ("x", x0, (x0, x0 + h)),
        ("x", x1, (x1 - h, x1)),
    )
    for axis, line, (t0, t1) in sides:
        lo, hi = (x0, x1) if axis == "y" else (y0, y1)
        gaps = [(a, c) for ax, ln, a, c in DOORS if ax == axis and abs(ln - line) < 1e-9]
        for s0, s1 in _spans(lo, hi, gaps):
            if axis == "y":
                b.box((s0, t0, 0.0), (s1, t1, top), m, f"{room.name}/wall")
            else:
                b.box((t0, s0, 0.0), (t1, s1, top), m, f"{room.name}/wall")


def _table(
    b: SceneBuilder,
    rect: tuple[float, float, float, float],
    z: float,
    top: Material,
    leg: Material,
    label: str,
) -> None:
    x0, y0, x1, y1 = rect
    b.box((x0, y0, z - 0.04), (x1, y1, z), top, f"{label}/top")
    w = 0.045
    for lx, ly in ((x0, y0), (x1 - w, y0), (x0, y1 - w), (x1 - w, y1 - w)):
        b.box((lx, ly, 0.0), (lx + w, ly + w, z - 0.04), leg, f"{label}/leg")


def _chair(
    b: SceneBuilder, cx: float, cy: float, back_dy: float, seat: Material, frame: Material, label: str
) -> None:
    """A chair with legs; its backrest on the side ``back_dy`` (-1 or +1 along y)."""
    s, w = 0.21, 0.04
    _table(b, (cx - s, cy - s, cx + s, cy + s), 0.46, seat, frame, label)
    yb = cy + back_dy * s
    y0, y1 = (yb - w, yb) if back_dy > 0 else (yb, yb + w)
    b.box((cx - s, y0, 0.46), (cx + s, y1, 0.92), frame, f"{label}/back")


def _hallway(b: SceneBuilder, p: _Palette) -> None:
    b.box(
        (0.05, 1.0, 0.0),
        (0.09, 1.9, 2.05),
        p((0.45, 0.2, 0.12), (0.38, 0.16, 0.1), Pattern.BANDS, 0.5),
        "hallway/entrance_door",
    )
    b.box(
        (0.05, 2.3, 0.0),
        (0.45, 3.6, 1.0),
        p((0.92, 0.92, 0.88), (0.75, 0.75, 0.72), Pattern.BANDS, 0.25),
        "hallway/shoe_cabinet",
    )
    b.box(
        (1.2, 4.05, 0.0),
        (2.4, 4.45, 0.45),
        p((0.1, 0.55, 0.55), (0.05, 0.4, 0.45), Pattern.NOISE, 0.08),
        "hallway/bench",
    )
    b.box(
        (2.91, 0.8, 0.7),
        (2.95, 1.6, 1.7),
        p((0.7, 0.8, 0.85), (0.5, 0.6, 0.7), Pattern.NOISE, 0.15),
        "hallway/mirror",
    )
    b.box(
        (0.3, 4.41, 1.0),
        (1.0, 4.45, 1.5),
        p((0.9, 0.2, 0.2), (0.2, 0.3, 0.9), Pattern.CHECKER, 0.1),
        "hallway/picture",
    )
    b.cylinder(2.6, 0.4, 0.22, 0.0, 0.04, p((0.2, 0.2, 0.2)), "hallway/coat_rack_base")
    b.cylinder(2.6, 0.4, 0.03, 0.04, 1.8, p((0.35, 0.25, 0.15)), "hallway/coat_rack")
    b.cylinder(
        0.35,
        0.35,
        0.13,
        0.0,
        0.55,
        p((0.95, 0.8, 0.1), (0.8, 0.6, 0.05), Pattern.BANDS, 0.1),
        "hallway/umbrella_stand",
    )


def _dining(b: SceneBuilder, p: _Palette) -> None:
    jitter = p.rng.uniform(-0.03, 0.03, (4, 2))
    wood = p((0.5, 0.25, 0.15), (0.4, 0.18, 0.1), Pattern.STRIPES, 0.1)
    _table(b, (4.2, 1.6, 5.8, 2.5), 0.76, wood, p((0.3, 0.15, 0.08)), "dining_room/table")
    seat, frame = p((0.85, 0.7, 0.3), (0.75, 0.6, 0.2), Pattern.CHECKER, 0.05), p((0.25, 0.12, 0.06))
    for i, (cx, cy, back) in enumerate(
        ((4.6, 1.45, -1.0), (5.4, 1.45, -1.0), (4.6, 2.65, 1.0), (5.4, 2.65, 1.0))
    ):
        _chair(b, cx + jitter[i, 0], cy + jitter[i, 1], back, seat, frame, f"dining_room/chair{i}")
    b.box(
        (3.6, 0.05, 0.0),
        (5.6, 0.5, 0.85),
        p((0.2, 0.5, 0.3), (0.15, 0.4, 0.22), Pattern.CHECKER, 0.25),
        "dining_room/sideboard",
    )
    b.cylinder(
        4.0,
        0.27,
        0.07,
        0.85,
        1.15,
        p((0.95, 0.95, 0.98), (0.2, 0.3, 0.8), Pattern.BANDS, 0.06),
        "dining_room/vase",
    )
    b.box(
        (5.3, 4.0, 0.0),
        (6.45, 4.45, 1.8),
        p((0.15, 0.3, 0.7), (0.8, 0.8, 0.85), Pattern.BANDS, 0.35),
        "dining_room/display_cabinet",
    )
    b.cylinder(3.35, 0.35, 0.2, 0.0, 0.45, p((0.75, 0.35, 0.2)), "dining_room/plant_pot")
    b.cylinder(
        3.35,
        0.35,
        0.28,
        0.45,
        1.1,
        p((0.15, 0.55, 0.15), (0.05, 0.3, 0.05), Pattern.NOISE, 0.06),
        "dining_room/plant",
    )
    b.box(
        (3.05, 0.8, 1.0),
        (3.09, 2.2, 1.6),
        p((0.95, 0.6, 0.1), (0.1, 0.45, 0.6), Pattern.STRIPES, 0.2),
        "dining_room/picture",
    )


def _kitchen(b: SceneBuilder, p: _Palette) -> None:
    body = p((0.93, 0.93, 0.9), (0.8, 0.8, 0.78), Pattern.STRIPES, 0.6)
    top = p((0.2, 0.2, 0.22), (0.4, 0.38, 0.36), Pattern.NOISE, 0.03)
    b.box((6.55, 0.05, 0.0), (9.2, 0.65, 0.88), body, "kitchen/counter")
    b.box((6.55, 0.05, 0.88), (9.2, 0.67, 0.92), top, "kitchen/worktop")
    b.box(
        (6.55, 0.05, 1.45),
        (9.2, 0.38, 2.2),
        p((0.6, 0.75, 0.3), (0.5, 0.65, 0.25), Pattern.STRIPES, 0.6),
        "kitchen/wall_cabinets",
    )
    b.box(
        (9.25, 0.05, 0.0),
        (9.95, 0.75, 1.9),
        p((0.75, 0.77, 0.8), (0.68, 0.7, 0.73), Pattern.NOISE, 0.2),
        "kitchen/fridge",
    )
    b.box((9.35, 0.8, 0.0), (9.95, 2.6, 0.88), body, "kitchen/side_counter")
    b.box((9.33, 0.8, 0.88), (9.95, 2.6, 0.92), top, "kitchen/side_worktop")
    _table(b, (7.4, 2.3, 8.4, 3.1), 0.76, p((0.95, 0.85, 0.2)), p((0.6, 0.6, 0.6)), "kitchen/table")
    b.cylinder(
        7.9,
        3.42,
        0.17,
        0.0,
        0.65,
        p((0.85, 0.1, 0.1), (0.6, 0.05, 0.05), Pattern.BANDS, 0.15),
        "kitchen/stool",
    )
    b.cylinder(
        9.75,
        4.25,
        0.15,
        0.0,
        0.6,
        p((0.55, 0.57, 0.6), (0.45, 0.47, 0.5), Pattern.STRIPES, 0.05),
        "kitchen/bin",
    )


#: Twin-room footprints in the room's own frame (cell corner at the origin): (x0, y0, x1, y1).
BED, NIGHTSTAND, WARDROBE, DESK, SEAT = (
    (0.30, 1.40, 1.90, 3.45),
    (2.00, 3.00, 2.50, 3.45),
    (3.30, 2.80, 4.95, 3.45),
    (0.05, 0.30, 0.65, 1.30),
    (0.75, 0.55, 1.20, 1.00),
)


def _twin(b: SceneBuilder, p: _Palette, room: Room) -> None:
    """Bedroom or living room: the same footprints, different heights, shapes and colours."""
    ox, oy = room.lo
    name = room.name

    def box(r: tuple[float, float, float, float], z0: float, z1: float, m: Material, label: str) -> None:
        b.box((ox + r[0], oy + r[1], z0), (ox + r[2], oy + r[3], z1), m, f"{name}/{label}")

    def table(
        r: tuple[float, float, float, float], z: float, top: Material, leg: Material, label: str
    ) -> None:
        _table(b, (ox + r[0], oy + r[1], ox + r[2], oy + r[3]), z, top, leg, f"{name}/{label}")

    if name == "bedroom":
        box(BED, 0.0, 0.55, p((0.95, 0.95, 0.97), (0.3, 0.45, 0.85), Pattern.STRIPES, 0.2), "bed")
        box((BED[0], 3.37, BED[2], BED[3]), 0.55, 1.05, p((0.35, 0.2, 0.1)), "headboard")
        box((0.45, 2.95, 1.75, 3.3), 0.55, 0.65, p((0.98, 0.98, 0.98)), "pillows")
        box(
            NIGHTSTAND, 0.0, 0.55, p((0.55, 0.35, 0.2), (0.45, 0.28, 0.15), Pattern.NOISE, 0.05), "nightstand"
        )
        b.cylinder(ox + 2.25, oy + 3.25, 0.08, 0.55, 0.9, p((0.95, 0.9, 0.6)), f"{name}/lamp")
        box(WARDROBE, 0.0, 2.0, p((0.85, 0.75, 0.6), (0.7, 0.6, 0.45), Pattern.STRIPES, 0.55), "wardrobe")
        table(DESK, 0.76, p((0.97, 0.97, 0.95)), p((0.5, 0.5, 0.52)), "desk")
        box((0.2, 0.6, 0.5, 0.9), 0.76, 0.78, p((0.1, 0.1, 0.12)), "laptop")
        box(SEAT, 0.0, 0.46, p((0.7, 0.1, 0.15)), "chair")
        box((1.15, SEAT[1], SEAT[2], SEAT[3]), 0.46, 0.95, p((0.55, 0.08, 0.12)), "chair_back")
    else:
        fabric = p((0.8, 0.15, 0.1), (0.65, 0.1, 0.08), Pattern.NOISE, 0.07)
        box(BED, 0.0, 0.42, fabric, "sofa")
        box((BED[0], 3.2, BED[2], BED[3]), 0.42, 0.85, fabric, "sofa_back")
        for x0, x1 in ((BED[0], BED[0] + 0.15), (BED[2] - 0.15, BED[2])):
            box((x0, BED[1], x1, 3.2), 0.42, 0.62, fabric, "sofa_arm")
        box(NIGHTSTAND, 0.0, 1.0, p((0.1, 0.1, 0.1)), "plant_stand")
        b.cylinder(
            ox + 2.25,
            oy + 3.225,
            0.2,
            1.0,
            1.45,
            p((0.2, 0.6, 0.1), (0.1, 0.35, 0.05), Pattern.NOISE, 0.05),
            f"{name}/plant",
        )
        box(WARDROBE, 0.0, 0.5, p((0.3, 0.3, 0.32), (0.2, 0.2, 0.22), Pattern.BANDS, 0.12), "tv_cabinet")
        box(
            (3.6, 3.3, 4.65, 3.38),
            0.55,
            1.15,
            p((0.05, 0.05, 0.08), (0.1, 0.15, 0.4), Pattern.NOISE, 0.3),
            "tv",
        )
        box((3.6, 3.32, 4.65, 3.36), 0.5, 0.55, p((0.05, 0.05, 0.05)), "tv_stand")
        table(
            DESK,
            0.52,
            p((0.6, 0.8, 0.9), (0.5, 0.7, 0.85), Pattern.NOISE, 0.1),
            p((0.05, 0.05, 0.05)),
            "side_table",
        )
        box(SEAT, 0.0, 0.40, p((1.0, 0.6, 0.1), (0.9, 0.45, 0.05), Pattern.NOISE, 0.05), "pouf")


def build_apartment(seed: int = 0) -> Scene:
    """The apartment for ``seed``: same seed, same scene (arrays equal), whatever the machine."""
    p = _Palette(seed)
    b = SceneBuilder()
    walls = {
        "hallway": p((0.8, 0.76, 0.68), (0.62, 0.58, 0.5), Pattern.BANDS, 0.45),
        "dining_room": p((0.88, 0.58, 0.46), (0.8, 0.5, 0.4), Pattern.STRIPES, 0.15),
        "kitchen": p((0.95, 0.95, 0.93), (0.7, 0.85, 0.75), Pattern.CHECKER, 0.15),
        "bedroom": p((0.55, 0.7, 0.9), (0.42, 0.58, 0.85), Pattern.NOISE, 0.1),
        "living_room": p((0.95, 0.88, 0.55), (0.85, 0.72, 0.38), Pattern.STRIPES, 0.3),
    }
    floors = {
        "hallway": p((0.75, 0.75, 0.73), (0.45, 0.45, 0.45), Pattern.CHECKER, 0.3),
        "dining_room": p((0.6, 0.4, 0.25), (0.5, 0.32, 0.2), Pattern.STRIPES, 0.12),
        "kitchen": p((0.9, 0.9, 0.88), (0.25, 0.25, 0.28), Pattern.CHECKER, 0.25),
        "bedroom": p((0.45, 0.5, 0.6), (0.35, 0.4, 0.5), Pattern.NOISE, 0.05),
        "living_room": p((0.78, 0.58, 0.36), (0.66, 0.46, 0.28), Pattern.BANDS, 0.18),
    }
    for room in ROOMS:
        b.room(room, floors[room.name])
        _room_walls(b, room, walls[room.name])
    # the outer skin closes the building; nothing sees it but it keeps rays from leaking through corners
    h, top, grey = HALF_WALL, WALL_HEIGHT, p((0.6, 0.6, 0.6))
    b.box((-h, -h, 0.0), (0.0, DEPTH + h, top), grey, "outside/wall")
    b.box((WIDTH, -h, 0.0), (WIDTH + h, DEPTH + h, top), grey, "outside/wall")
    b.box((0.0, -h, 0.0), (WIDTH, 0.0, top), grey, "outside/wall")
    b.box((0.0, DEPTH, 0.0), (WIDTH, DEPTH + h, top), grey, "outside/wall")
    _hallway(b, p)
    _dining(b, p)
    _kitchen(b, p)
    for room in ROOMS[3:]:
        _twin(b, p, room)
    symmetric = SymmetricRooms("bedroom", "living_room", translation(*TWIN_OFFSET))
    return b.build(p((0.5, 0.5, 0.5)), symmetric, seed)
