"""F-formations: how each kind is laid out, where a newcomer joins it, and how it is viewed.

Every formation is built around its o-space centre ``c`` and a *joining direction* ``j`` (a unit
vector from ``c`` toward the preferred joining spot, angle ``join_yaw``). Members stand on the
p-space ring around ``c`` and face it (with noise), as Kendon describes.

Layouts (angles of the members around ``c`` are measured from ``j``):

============  ======  =========================================================================
kind          people  layout
============  ======  =========================================================================
face-to-face  2       at +-90 deg, facing each other across the o-space (0.9-1.5 m apart)
side-by-side  2       shoulder to shoulder behind ``c`` (0.7-1.1 m apart), facing ``j`` turned
                      10-20 deg inward: ``c`` is the shared space in front of them
L-shaped      2       at 180 +- 45 deg, facing ``c``: their bodies are at right angles
triangle      3       at +-(68..78) deg and 180 deg: an isosceles triangle whose open side,
                      the widest gap (136-156 deg against 102-112 deg), faces ``j``
circle        4-6     evenly round the ring, the gap at ``j`` 30 % wider than the others
semicircle    3-5     evenly on the far half (90..270 deg), sharing a focus at ``c``
============  ======  =========================================================================

Joining rule (all kinds, also recorded groups): sort the members' directions around ``c``; every
gap within ``JOIN_GAP_TOLERANCE`` of the widest is a joining gap (face-to-face has two). The spot
lies on the gap's bisector at the members' mean ring radius, pushed outward until the robot's
edge stays outside every member's intimate space (0.45 m); the robot faces ``c`` there.

Viewing (approach) angle, after the paper: for a camera at ``p`` let ``d`` be the angle of
``p - c`` measured from ``j``. The paper's angle is ``d - 90 deg``: -90 deg looks from the
joining side, 0 deg looks along the members' line (the occlusion cases face-to-face 0 and
side-by-side 0), +90 deg looks from the far side. The other half circle is folded back by the
formation's symmetry: every kind is mirror-symmetric about the ``j`` axis, so ``d -> |d|``;
face-to-face is point-symmetric as well, so it folds by a half turn (``d -> d mod 180``), which
keeps left and right in the image, and its +90 view is its -90 view (its bins are -90..60).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fjoin_env.geometry import angular_gaps, wrap_angle

FORMATIONS: tuple[str, ...] = (
    "face-to-face",
    "side-by-side",
    "L-shaped",
    "triangle",
    "circle",
    "semicircle",
)
PAPER_FORMATIONS: tuple[str, ...] = FORMATIONS[:4]
OTHER = "other"  # a recorded group that matches none of the known shapes
ALL_FORMATIONS: tuple[str, ...] = FORMATIONS + (OTHER,)
_KNOWN = frozenset(ALL_FORMATIONS)

VIEW_BINS_DEG: tuple[int, ...] = (-90, -60, -30, 0, 30, 60, 90)

INTIMATE_SPACE = 0.45  # [m] Hall's intimate distance, measured from a member's centre
PERSONAL_SPACE = 1.2  # [m] Hall's personal distance
JOIN_GAP_TOLERANCE = math.radians(20.0)  # [rad] gaps this close to the widest also take a spot
SPOT_MARGIN = 0.05  # [m] kept beyond the intimate space, so standing on the spot violates none
FACE_TO_FACE_FROM_DEG = 135.0  # [deg] a pair whose facings are this far apart faces each other
POSITION_JITTER = 0.04  # [m] std of members' placement noise
BODY_YAW_NOISE = math.radians(6.0)  # [rad] std of members' body orientation noise


@dataclass
class GroupTruth:
    """Ground truth of one conversational group."""

    members: np.ndarray  # indices into the scene's people
    formation: str
    center: np.ndarray  # [m] o-space centre (2,)
    radius: float  # [m] mean distance of members to the centre (p-space ring)
    join_yaw: float  # [rad] preferred joining direction from the centre
    spots: np.ndarray  # (k, 3): x [m], y [m], heading [rad] facing the centre
    extras: dict = field(default_factory=dict)


def check_formation(kind: str) -> str:
    """Return ``kind`` if it is a known formation name, else raise a clear error."""
    if kind not in ALL_FORMATIONS:
        raise ValueError(f"unknown formation {kind!r}; known: {', '.join(ALL_FORMATIONS)}")
    return kind


def default_size(kind: str, rng: np.random.Generator) -> int:
    """Number of members for ``kind``, drawn where the kind allows a range."""
    check_formation(kind)
    if kind == "triangle":
        return 3
    if kind == "circle":
        return int(rng.integers(4, 7))
    if kind == "semicircle":
        return int(rng.integers(3, 6))
    if kind == OTHER:
        raise ValueError("an 'other' formation cannot be generated, only recognised")
    return 2


def layout(
    kind: str, rng: np.random.Generator, n_people: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Members of a formation in its own frame (centre at 0, ``j`` along +x), noise-free.

    Returns ``(positions (n, 2) [m], body_yaw (n,) [rad])``.
    """
    check_formation(kind)
    n = default_size(kind, rng) if n_people is None else int(n_people)
    if kind == "face-to-face":
        half = rng.uniform(0.9, 1.5) / 2.0
        pos = np.array([[0.0, half], [0.0, -half]])
        return pos, _facing_center(pos)
    if kind == "side-by-side":
        half = rng.uniform(0.7, 1.1) / 2.0
        depth = rng.uniform(0.45, 0.65)
        pos = np.array([[-depth, half], [-depth, -half]])
        inward = math.radians(rng.uniform(10.0, 20.0))
        return pos, np.array([-inward, inward])
    if kind == "L-shaped":
        radius = rng.uniform(0.6, 0.9)
        ang = np.radians([135.0, 225.0])
        pos = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return pos, _facing_center(pos)
    if kind == "triangle":
        radius = rng.uniform(0.65, 0.9)
        side = rng.uniform(68.0, 78.0)
        ang = np.radians([side, 180.0, -side])
        pos = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return pos, _facing_center(pos)
    if kind == "circle":
        if not 4 <= n <= 8:
            raise ValueError(f"a circle has 4-8 people, got {n}")
        base = 360.0 / n
        gap = 1.3 * base
        rest = (360.0 - gap) / (n - 1)
        ang = np.radians(gap / 2.0 + rest * np.arange(n))
        neighbour = rng.uniform(0.8, 1.2)
        radius = neighbour / (2.0 * math.sin(math.radians(rest) / 2.0))
        pos = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return pos, _facing_center(pos)
    if kind == "semicircle":
        if not 3 <= n <= 6:
            raise ValueError(f"a semicircle has 3-6 people, got {n}")
        ang = np.radians(90.0 + 180.0 * np.arange(n) / (n - 1))
        neighbour = rng.uniform(0.75, 1.1)
        radius = neighbour / (2.0 * math.sin(math.pi / (n - 1) / 2.0))
        pos = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return pos, _facing_center(pos)
    raise ValueError(f"cannot generate formation {kind!r}")


def _facing_center(pos: np.ndarray) -> np.ndarray:
    return np.arctan2(-pos[:, 1], -pos[:, 0])


def generate(
    kind: str,
    center: np.ndarray,
    join_yaw: float,
    rng: np.random.Generator,
    n_people: int | None = None,
    jitter: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Place a formation in the world: ``(positions (n, 2) [m], body_yaw (n,) [rad])``."""
    local, yaw = layout(kind, rng, n_people)
    c, s = math.cos(join_yaw), math.sin(join_yaw)
    rot = np.array([[c, -s], [s, c]])
    pos = local @ rot.T + np.asarray(center, dtype=float)
    yaw = yaw + join_yaw
    if jitter:
        pos = pos + rng.normal(0.0, POSITION_JITTER, pos.shape)
        yaw = yaw + rng.normal(0.0, BODY_YAW_NOISE, yaw.shape)
    return pos, np.array([wrap_angle(a) for a in yaw])


def joining_spots(
    positions: np.ndarray,
    center: np.ndarray,
    robot_radius: float = 0.25,
    intimate: float = INTIMATE_SPACE,
    tolerance: float = JOIN_GAP_TOLERANCE,
) -> np.ndarray:
    """Socially correct joining spots of a group: ``(k, 3)`` rows of x, y [m], heading [rad].

    Rows are ordered widest gap first.
    """
    ring = _Ring(positions, center)
    if ring.n == 0:
        raise ValueError("a group needs at least one member to have a joining spot")
    return ring.spots(robot_radius, intimate, tolerance)


def describe_group(
    positions: np.ndarray,
    body_yaw: np.ndarray,
    center: np.ndarray,
    robot_radius: float = 0.25,
) -> tuple[np.ndarray, str, float]:
    """``(joining_spots, recognise, ring_radius)`` of one group, the same values as the three
    calls, from one pass over the members' directions round the centre (a per-frame caller's
    shortcut: each call alone recomputes them)."""
    ring = _Ring(positions, center)
    if ring.n == 0:
        raise ValueError("a group needs at least one member to have a joining spot")
    return ring.spots(robot_radius), _shape_name(ring, body_yaw), ring.radius


class _Ring:
    """A group's members round its o-space centre, as the functions above read them: offsets
    ``rel`` from the centre, their squared lengths, the mean ring radius and the gaps between
    the members' directions (:func:`fjoin_env.geometry.angular_gaps`), each computed once."""

    def __init__(self, positions: np.ndarray, center: np.ndarray) -> None:
        self.positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        self.center = np.asarray(center, dtype=float)
        self.n = len(self.positions)
        self.rel = self.positions - self.center
        if self.n == 0:
            return
        self.radius = _mean_distance(self.rel)
        self.start, self.width = angular_gaps(np.arctan2(self.rel[:, 1], self.rel[:, 0]))
        self.rel_sq = np.add.reduce(self.rel * self.rel, axis=1)  # np.sum without its wrapper

    def spots(
        self,
        robot_radius: float,
        intimate: float = INTIMATE_SPACE,
        tolerance: float = JOIN_GAP_TOLERANCE,
    ) -> np.ndarray:
        # joining_spots' rule (module docstring); Python floats for the few gaps' scalars.
        order = (-self.width).argsort(kind="stable").tolist()  # np.argsort without its wrapper
        start, width = self.start.tolist(), self.width.tolist()
        widest = width[order[0]]
        cx, cy = float(self.center[0]), float(self.center[1])
        spots = []
        for k in order:
            if width[k] < widest - tolerance:
                break
            bisector = start[k] + width[k] / 2.0
            c, s = math.cos(bisector), math.sin(bisector)
            radius = self.clear_radius(
                np.array([c, s]), self.radius, robot_radius + intimate + SPOT_MARGIN
            )
            spots.append([cx + radius * c, cy + radius * s, wrap_angle(bisector + math.pi)])
        return np.array(spots)

    def clear_radius(self, u: np.ndarray, start: float, clearance: float) -> float:
        # Closed form of the smallest r >= start with |c + r u - p_i| >= clearance for every
        # member.
        # (The reductions as ufunc methods: .any() and .max() add Python wrappers.)
        radius = max(start, 0.3)
        along = self.rel @ u
        across2 = self.rel_sq - along * along
        clearance2 = clearance**2
        inside = across2 < clearance2
        if np.logical_or.reduce(inside):
            reach = along[inside] + np.sqrt(clearance2 - across2[inside])
            radius = max(radius, float(np.maximum.reduce(reach)))
        return radius


def _mean_distance(rel: np.ndarray) -> float:
    # np.mean's own sum and division (the same number), without its Python wrapper.
    return float(np.add.reduce(np.hypot(rel[:, 0], rel[:, 1])) / len(rel))


def ring_radius(positions: np.ndarray, center: np.ndarray) -> float:
    """Mean distance [m] of members to the o-space centre."""
    rel = np.asarray(positions, dtype=float).reshape(-1, 2) - np.asarray(center, dtype=float)
    return _mean_distance(rel)


def viewing_angle(
    kind: str,
    center: Sequence[float] | np.ndarray,
    join_yaw: float,
    camera_xy: Sequence[float] | np.ndarray,
) -> float:
    """The paper's approach (viewing) angle [deg] in -90..90, folded by the kind's symmetry."""
    if kind not in _KNOWN:
        check_formation(kind)
    dx, dy = float(camera_xy[0]) - float(center[0]), float(camera_xy[1]) - float(center[1])
    rel = math.degrees(wrap_angle(math.atan2(dy, dx) - join_yaw))
    if kind == "face-to-face":
        return (rel % 180.0) - 90.0
    return abs(rel) - 90.0


def viewing_bin(kind: str, angle_deg: float) -> int:
    """Nearest of the paper's seven bins; face-to-face maps its +90 view onto -90."""
    b = int(max(-90, min(90, 30 * round(angle_deg / 30.0))))
    if kind == "face-to-face" and b == 90:
        b = -90
    return b


def make_truth(
    kind: str,
    members: np.ndarray,
    positions: np.ndarray,
    center: np.ndarray,
    join_yaw: float,
    robot_radius: float = 0.25,
) -> GroupTruth:
    """Ground truth for a group whose members stand at ``positions``."""
    center = np.asarray(center, dtype=float)
    return GroupTruth(
        members=np.asarray(members, dtype=int),
        formation=check_formation(kind),
        center=center,
        radius=ring_radius(positions, center),
        join_yaw=float(join_yaw),
        spots=joining_spots(
            positions,
            center,
            robot_radius=robot_radius,
            # Face to face is point-symmetric: both sides are joining gaps, whatever the
            # placement noise does to their widths.
            tolerance=math.pi if kind == "face-to-face" else JOIN_GAP_TOLERANCE,
        ),
    )


def recognise(positions: np.ndarray, body_yaw: np.ndarray, center: np.ndarray) -> str:
    """Name the known shape a group's arrangement matches, or ``"other"``.

    Used for recorded groups, whose formation type nobody annotated. Two people are told apart
    by the angle between their facing directions (opposed: face-to-face, parallel:
    side-by-side, about square: L-shaped); larger groups by how much of the ring they leave
    open (widest gap) and how even the other gaps are.
    """
    n = len(np.asarray(positions, dtype=float).reshape(-1, 2))
    if n < 2:
        return OTHER
    if n == 2:
        return _shape_name_of_pair(body_yaw)
    return _shape_name(_Ring(positions, center), body_yaw)


def _shape_name(ring: _Ring, body_yaw: np.ndarray) -> str:
    # recognise's rule for the members of ``ring``.
    n = ring.n
    if n < 2:
        return OTHER
    if n == 2:
        return _shape_name_of_pair(body_yaw)
    widest = math.degrees(float(np.maximum.reduce(ring.width)))
    if n == 3:
        return "triangle" if widest <= 170.0 else "semicircle"
    if widest >= 150.0 and n <= 6:
        return "semicircle"
    if widest < 150.0 and n <= 8:
        return "circle"
    return OTHER


def facings_apart_deg(body_yaw: np.ndarray) -> float:
    """The angle [deg, 0..180] between a pair's two facing directions ``body_yaw`` (2,) [rad]."""
    yaw = np.asarray(body_yaw, dtype=float)
    return abs(math.degrees(wrap_angle(float(yaw[0] - yaw[1]))))


def _shape_name_of_pair(body_yaw: np.ndarray) -> str:
    between = facings_apart_deg(body_yaw)
    if between >= FACE_TO_FACE_FROM_DEG:
        return "face-to-face"
    if between <= 45.0:
        return "side-by-side"
    return "L-shaped"
