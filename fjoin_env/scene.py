"""Scenes: who stands where, which groups they form, what clutter is in the room.

:func:`build_scene` is the one place a scene is made from config and a generator. A
:class:`Scene` holds the live state of the people as arrays (the env moves them in place), the
ground truth of every group, the static clutter and the robot's start pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fjoin_env import formations as F
from fjoin_env.body import Appearance, sample_appearance
from fjoin_env.geometry import wrap_angle

MEMBER, ALONE, NEAR_GROUP, WALKER = "member", "alone", "near_group", "walker"
LANE_LENGTH = 1.2  # [m] straight out from a joining spot kept free, so the spot can be reached


class PlacementError(RuntimeError):
    """Raised when rejection sampling cannot place an object within its budget of tries."""


@dataclass(frozen=True)
class Obstacle:
    """Static clutter: a table (box) or a plant (circle), or a wall segment."""

    kind: str  # "table" | "plant" | "wall"
    center: tuple[float, float]  # [m]
    size: tuple[float, float]  # [m] box extents (table, wall: length x thickness); plant: (r, r)
    yaw: float  # [rad]
    height: float  # [m] seen by the camera

    @property
    def radius(self) -> float:
        """Radius [m] of a circle that contains the obstacle's footprint."""
        return 0.5 * math.hypot(*self.size) if self.kind != "plant" else self.size[0]


@dataclass
class Scene:
    """People (as arrays indexed by person), groups, clutter and the robot's start."""

    positions: np.ndarray  # (N, 2) [m]
    body_yaw: np.ndarray  # (N,) [rad]
    head_offset: np.ndarray  # (N,) [rad] head yaw relative to the body
    velocities: np.ndarray  # (N, 2) [m/s], non-zero for walkers
    roles: list[str]
    group_of: np.ndarray  # (N,) group index, -1 for people in no group
    appearances: list[Appearance]
    groups: list[F.GroupTruth]
    obstacles: list[Obstacle]
    room_size: tuple[float, float]  # [m]
    robot_start: np.ndarray  # (3,) x [m], y [m], yaw [rad]
    target_group: int
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    source: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.ids.size != len(self.positions):
            self.ids = np.arange(len(self.positions))

    @property
    def n_people(self) -> int:
        return len(self.positions)

    @property
    def target(self) -> F.GroupTruth:
        return self.groups[self.target_group]

    @property
    def head_yaw(self) -> np.ndarray:
        """World head yaw [rad] of everyone."""
        return self.body_yaw + self.head_offset


def build_scene(config: dict[str, Any], rng: np.random.Generator) -> Scene:
    """Make a scene from a validated config; every random draw comes from ``rng``."""
    if config["scene"].get("recorded"):
        from fjoin_env.recorded import scene_from_recording

        return scene_from_recording(config, rng)
    return _SceneBuilder(config, rng).build()


class _SceneBuilder:
    def __init__(self, config: dict[str, Any], rng: np.random.Generator) -> None:
        self.cfg = config
        self.rng = rng
        width, depth = (float(v) for v in config["room"]["size"])
        self.room = (width, depth)
        self.person_radius = float(config["people"]["radius"])
        self.robot_radius = float(config["robot"]["radius"])
        self.tries = int(config["scene"]["max_placement_tries"])
        self.positions: list[np.ndarray] = []
        self.yaws: list[float] = []
        self.roles: list[str] = []
        self.group_of: list[int] = []
        self.velocities: list[np.ndarray] = []
        self.groups: list[F.GroupTruth] = []
        self.rings: list[tuple[np.ndarray, float]] = []  # (centre, outer radius)
        self.obstacles: list[Obstacle] = []

    def _count(self, key: str) -> int:
        lo, hi = self.cfg["scene"][key]
        return int(self.rng.integers(int(lo), int(hi) + 1))

    def _inside(self, xy: np.ndarray, margin: float) -> bool:
        return bool(
            margin <= xy[0] <= self.room[0] - margin and margin <= xy[1] <= self.room[1] - margin
        )

    def _sample_point(self, margin: float) -> np.ndarray:
        return np.array(
            [
                self.rng.uniform(margin, self.room[0] - margin),
                self.rng.uniform(margin, self.room[1] - margin),
            ]
        )

    def build(self) -> Scene:
        for _ in range(self._count("n_groups")):
            self._place_group()
        for _ in range(self._count("outliers")):
            self._place_outlier()
        for _ in range(self._count("clutter")):
            self._place_clutter()
        n = len(self.positions)
        positions = np.array(self.positions).reshape(n, 2)
        target = self._choose_target_and_start()
        head = np.zeros(n)
        return Scene(
            positions=positions,
            body_yaw=np.array(self.yaws, dtype=float),
            head_offset=head,
            velocities=np.array(self.velocities, dtype=float).reshape(n, 2),
            roles=list(self.roles),
            group_of=np.array(self.group_of, dtype=int),
            appearances=[sample_appearance(self.rng) for _ in range(n)],
            groups=self.groups,
            obstacles=self.obstacles + self._walls(),
            room_size=self.room,
            robot_start=self.robot_start,
            target_group=target,
        )

    # -- groups ------------------------------------------------------------------------------
    def _place_group(self) -> None:
        kinds = self.cfg["scene"]["formations"]
        kind = str(kinds[self.rng.integers(len(kinds))])
        sep = float(self.cfg["scene"]["group_separation"])
        for _ in range(self.tries):
            join_yaw = float(self.rng.uniform(-math.pi, math.pi))
            pos, yaw = F.generate(kind, np.zeros(2), join_yaw, self.rng)
            outer = float(np.max(np.hypot(pos[:, 0], pos[:, 1]))) + self.person_radius
            # Room to walk round the group between its ring and the walls.
            spot_room = outer + 2.0 * self.robot_radius + 0.9
            center = self._sample_point(spot_room + 0.2)
            if any(np.hypot(*(center - c)) < outer + r + sep for c, r in self.rings):
                continue
            if not self._clear_of_people(pos + center, 2 * self.person_radius + 0.2):
                continue
            base = len(self.positions)
            members = np.arange(base, base + len(pos))
            truth = F.make_truth(kind, members, pos + center, center, join_yaw, self.robot_radius)
            if not all(self._inside(s[:2], self.robot_radius + 0.1) for s in truth.spots):
                continue
            for p, a in zip(pos + center, yaw):
                self._add_person(p, float(a), MEMBER, len(self.groups))
            self.groups.append(truth)
            self.rings.append((center, outer))
            return
        raise PlacementError(
            f"could not place a {kind} group in a {self.room[0]} x {self.room[1]} m room "
            f"after {self.tries} tries; use a larger room.size or fewer scene.n_groups"
        )

    def _add_person(self, xy: np.ndarray, yaw: float, role: str, group: int) -> None:
        self.positions.append(np.asarray(xy, dtype=float))
        self.yaws.append(wrap_angle(yaw))
        self.roles.append(role)
        self.group_of.append(group)
        self.velocities.append(np.zeros(2))

    def _clear_of_people(self, points: np.ndarray, clearance: float) -> bool:
        if not self.positions:
            return True
        existing = np.array(self.positions)
        d = np.hypot(*(points[:, None, :] - existing[None, :, :]).transpose(2, 0, 1))
        return bool((d >= clearance).all())

    def _clear_of_rings(self, xy: np.ndarray, margin: float) -> bool:
        return all(np.hypot(*(xy - c)) >= r + margin for c, r in self.rings)

    def _clear_of_obstacles(self, xy: np.ndarray, margin: float) -> bool:
        return all(
            np.hypot(*(xy - np.array(o.center))) >= o.radius + margin for o in self.obstacles
        )

    def _clear_of_spots(self, xy: np.ndarray, margin: float) -> bool:
        """Clear of every joining spot and of its run-in lane (``LANE_LENGTH`` straight out)."""
        for g in self.groups:
            for sx, sy, heading in g.spots:
                outward = np.array([-math.cos(heading), -math.sin(heading)])
                # min/max on the float: np.clip's per-call cost on a scalar is ~10x higher.
                along = min(max(float((xy - (sx, sy)) @ outward), 0.0), LANE_LENGTH)
                if np.hypot(*(xy - (sx, sy) - along * outward)) < margin:
                    return False
        return True

    # -- outliers ----------------------------------------------------------------------------
    def _place_outlier(self) -> None:
        kinds = self.cfg["scene"]["outlier_kinds"]
        kind = str(kinds[self.rng.integers(len(kinds))])
        margin = self.person_radius + 0.3
        for _ in range(self.tries):
            if kind == NEAR_GROUP and self.groups:
                g = self.groups[int(self.rng.integers(len(self.groups)))]
                ang = float(self.rng.uniform(-math.pi, math.pi))
                dist = g.radius + self.rng.uniform(0.7, 1.3)
                xy = g.center + dist * np.array([math.cos(ang), math.sin(ang)])
                # Turned away from the o-space: between 60 and 180 deg off facing it.
                away = float(self.rng.uniform(math.radians(60), math.pi)) * self.rng.choice([-1, 1])
                yaw = ang + math.pi + away
                ring_margin = 0.35
            else:
                xy = self._sample_point(margin)
                yaw = float(self.rng.uniform(-math.pi, math.pi))
                ring_margin = 1.5
            if not self._inside(xy, margin):
                continue
            if not self._clear_of_rings(xy, ring_margin):
                continue
            if not self._clear_of_people(xy[None, :], 2 * self.person_radius + 0.4):
                continue
            if not self._clear_of_spots(xy, self.robot_radius + self.person_radius + 0.3):
                continue
            role = ALONE if kind == NEAR_GROUP and not self.groups else kind
            self._add_person(xy, yaw, role, -1)
            if role == WALKER:
                speed = self.rng.uniform(*self.cfg["people"]["walker_speed"])
                self.velocities[-1] = speed * np.array([math.cos(yaw), math.sin(yaw)])
            return
        raise PlacementError(
            f"could not place a {kind} outlier after {self.tries} tries; "
            "use a larger room.size or fewer scene.outliers"
        )

    # -- clutter -----------------------------------------------------------------------------
    def _place_clutter(self) -> None:
        is_table = bool(self.rng.random() < 0.5)
        for _ in range(self.tries):
            if is_table:
                size = (float(self.rng.uniform(0.6, 1.2)), float(self.rng.uniform(0.6, 0.9)))
                obstacle_h = float(self.rng.uniform(0.72, 1.1))
            else:
                r = float(self.rng.uniform(0.18, 0.3))
                size = (r, r)
                obstacle_h = float(self.rng.uniform(0.9, 1.7))
            xy = self._sample_point(0.5)
            o = Obstacle(
                kind="table" if is_table else "plant",
                center=(float(xy[0]), float(xy[1])),
                size=size,
                yaw=float(self.rng.uniform(-math.pi, math.pi)),
                height=obstacle_h,
            )
            if not self._clear_of_rings(xy, o.radius + 2 * self.robot_radius + 0.2):
                continue
            if not self._clear_of_people(xy[None, :], o.radius + self.person_radius + 0.3):
                continue
            if not self._clear_of_spots(xy, o.radius + self.robot_radius + 0.4):
                continue
            if not self._clear_of_obstacles(xy, o.radius + 2 * self.robot_radius + 0.1):
                continue
            self.obstacles.append(o)
            return
        raise PlacementError(f"could not place clutter after {self.tries} tries")

    def _walls(self) -> list[Obstacle]:
        if not self.cfg["room"]["walls"]:
            return []
        w, h = self.room
        t = 0.1
        return [
            Obstacle("wall", (w / 2, -t / 2), (w + 2 * t, t), 0.0, 2.5),
            Obstacle("wall", (w / 2, h + t / 2), (w + 2 * t, t), 0.0, 2.5),
            Obstacle("wall", (-t / 2, h / 2), (h + 2 * t, t), math.pi / 2, 2.5),
            Obstacle("wall", (w + t / 2, h / 2), (h + 2 * t, t), math.pi / 2, 2.5),
        ]

    # -- robot -------------------------------------------------------------------------------
    def _choose_target_and_start(self) -> int:
        chosen = self.cfg["scene"]["target_group"]
        if chosen != "nearest" and chosen >= len(self.groups):
            raise ValueError(
                f"config scene.target_group={chosen} but the scene has {len(self.groups)} groups"
            )
        anchor = self.groups[0 if chosen == "nearest" else int(chosen)]
        lo, hi = self.cfg["robot"]["start_distance"]
        noise = float(self.cfg["robot"]["start_heading_noise"])
        clearance = self.robot_radius + self.person_radius + 0.5
        for _ in range(self.tries):
            dist = float(self.rng.uniform(max(lo, anchor.radius + clearance), max(hi, lo)))
            ang = float(self.rng.uniform(-math.pi, math.pi))
            xy = anchor.center + dist * np.array([math.cos(ang), math.sin(ang)])
            if not self._inside(xy, self.robot_radius + 0.2):
                continue
            if not self._clear_of_rings(xy, self.robot_radius + 0.5):
                continue
            if not self._clear_of_people(xy[None, :], clearance):
                continue
            if not self._clear_of_obstacles(xy, self.robot_radius + 0.3):
                continue
            yaw = wrap_angle(ang + math.pi + float(self.rng.normal(0.0, noise)))
            self.robot_start = np.array([xy[0], xy[1], yaw])
            break
        else:
            raise PlacementError(f"could not place the robot after {self.tries} tries")
        if chosen != "nearest":
            return int(chosen)
        dists = [np.hypot(*(g.center - self.robot_start[:2])) for g in self.groups]
        return int(np.argmin(dists))
