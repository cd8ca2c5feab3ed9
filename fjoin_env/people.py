"""How the simulated people behave between two env steps.

- Conversation: each group has a speaker, who changes at random (a Poisson process); listeners
  turn their heads toward the speaker and the speaker toward a listener, within the head's
  range relative to the body. People alone look around slowly.
- Walkers cross the room at their own speed, steering away from people, the robot and
  obstacles, and turning back at the walls.
- Accommodation: as the robot closes in on a joining spot, the two members beside that spot
  step aside a little (at most ``max_shift``) and keep facing the o-space, opening the circle.

All of it is driven by the generator passed in; nothing here touches the physics.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from fjoin_env.geometry import wrap_angles
from fjoin_env.scene import WALKER, Scene

PUSH_RANGE = 1.2  # [m] walkers feel people and clutter this close


@dataclass
class Crowd:
    """The behavioural state of a scene's people."""

    scene: Scene
    config: dict[str, Any]
    rng: np.random.Generator
    home: np.ndarray = field(init=False)  # (N, 2) [m] where members stand before accommodating
    look_at: np.ndarray = field(init=False)  # (N,) index of whom each person looks at, -1: none
    idle_target: np.ndarray = field(init=False)  # (N,) head offset people alone drift to [rad]
    walkers: np.ndarray = field(init=False)
    walker_speed: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        s = self.scene
        self.home = s.positions.copy()
        self.stale_targets = True
        self.look_at = np.full(s.n_people, -1, dtype=int)
        self.idle_target = np.zeros(s.n_people)
        for g in range(len(s.groups)):
            self._new_speaker(g)
        self.walkers = np.array([i for i, r in enumerate(s.roles) if r == WALKER], dtype=int)
        self.walker_list = self.walkers.tolist()
        self.walker_speed = np.hypot(s.velocities[:, 0], s.velocities[:, 1]).tolist()
        cfg = self.config["people"]
        self.max_head = float(cfg["max_head_offset"])
        self.head_rate = float(cfg["head_turn_rate"])
        self.change_rate = float(cfg["speaker_change_rate"])
        self.walk_margin = margin = float(cfg["radius"]) + 0.15  # [m] walkers keep off the walls
        w, h = s.room_size
        self.turn_back = (margin + 0.3, w - margin - 0.3, margin + 0.3, h - margin - 0.3)
        # Single numbers are written through memoryviews of the scene's arrays: numpy's
        # __setitem__ costs several times more per number.
        self._positions = _writable_floats(s, "positions")
        self._velocities = _writable_floats(s, "velocities")
        self._body_yaw = _writable_floats(s, "body_yaw")
        accommodation = self.config["accommodation"]
        self.accommodate = bool(accommodation["enabled"])
        self.onset = float(accommodation["onset_distance"])
        # Who talks never changes (new speakers come from the same groups): people alone and
        # members of one-person groups look at nobody.
        self.alone = self.look_at < 0
        self.n_alone = int(np.count_nonzero(self.alone))
        self.talking = (~self.alone).tolist()
        self.n_people = s.n_people
        self.group_indices = list(range(len(s.groups)))
        # Clutter a walker can feel, as (x, y, squared reach): the push acts within 1.2 m of a
        # footprint, so clutter farther than 1.2 m plus its radius (and 1 cm to spare for
        # rounding) from a walker cannot push, and its closest point need not be computed.
        self.clutter_reach = [
            (float(o.center[0]), float(o.center[1]), (PUSH_RANGE + o.radius + 0.01) ** 2)
            for o in s.obstacles
            if o.kind != "wall"
        ]
        self.shifted = False
        self.accommodated: list[int] = []  # members who stepped aside this step
        self._beside_cache: dict[tuple[float, float], list] = {}
        center = s.target.center if s.groups else (math.nan, math.nan)
        self.target_center = (float(center[0]), float(center[1]))
        self._p_change_dt = math.nan
        # Start with heads already turned, as people mid-conversation are.
        self._head_offset = _writable_floats(s, "head_offset")
        s.head_offset[:] = self.targets = self._head_targets()
        self.turning: list[int] = []  # people whose head is not on its target yet
        self.stale_targets = True  # the first step looks again, as after any change

    def _new_speaker(self, g: int) -> None:
        members = self.scene.groups[g].members
        if len(members) < 2:
            return
        speaker = int(members[self.rng.integers(len(members))])
        others = members[members != speaker]
        self.look_at[members] = speaker
        self.look_at[speaker] = int(others[self.rng.integers(len(others))])
        self.stale_targets = True

    def _head_targets(self) -> np.ndarray:
        s = self.scene
        looking = self.look_at >= 0
        target_idx = np.where(looking, self.look_at, np.arange(s.n_people))
        d = s.positions[target_idx] - s.positions
        toward = wrap_angles(np.arctan2(d[:, 1], d[:, 0]) - s.body_yaw)
        target = np.where(looking, toward, self.idle_target)
        return np.minimum(np.maximum(target, -self.max_head), self.max_head)

    def step(
        self,
        dt: float,
        robot_x: float,
        robot_y: float,
        spot: Sequence[float] | np.ndarray | None,
        obstacle_points: Callable[[float, float], list[tuple[float, float]]],
    ) -> list[int]:
        """Advance everyone by ``dt`` [s]; return the indices of people who moved.

        ``spot``: the joining spot the robot heads for (x, y [m], ...), or ``None``;
        ``obstacle_points(x, y)``: the closest point of each piece of the scene's clutter (its
        non-wall obstacles, in scene order) to ``(x, y)``.
        """
        if not self.n_people:
            return []
        s = self.scene
        if dt != self._p_change_dt:
            self._p_change_dt = dt
            self._p_change = 1.0 - math.exp(-self.change_rate * dt)
        p_change, rng = self._p_change, self.rng
        for g in self.group_indices:
            if rng.random() < p_change:
                self._new_speaker(g)
        if self.n_alone and rng.random() < 0.05:
            self.idle_target[self.alone] = rng.uniform(-self.max_head, self.max_head, self.n_alone)
            self.stale_targets = True
        if self.stale_targets:
            self.targets = self._head_targets()
            self.stale_targets = False
            self._target_list = self.targets.tolist()
            self.turning = np.flatnonzero(self.targets != s.head_offset).tolist()
        if self.turning:
            self._turn_heads(self.head_rate * dt)
        moved = self._walk(dt, robot_x, robot_y, obstacle_points) if self.walker_list else []
        self.accommodated = (
            self._accommodate(dt, robot_x, robot_y, spot)
            if spot is not None and self.accommodate
            else []
        )
        moved += self.accommodated
        # Someone in a conversation moved: the heads that follow them need new targets.
        if moved and not self.stale_targets:
            talking = self.talking
            self.stale_targets = any(talking[i] for i in moved)
        return moved

    def target_ring(self) -> tuple[float, float, float]:
        """The target group's o-space as its members stand now: centre (x, y) and ring radius [m].

        Members stepping aside carry their o-space with them: its centre moves by their mean
        step from home and its radius is their mean distance from it.
        """
        members = self.scene.target.members
        now = self.scene.positions[members]
        center = self.scene.target.center + (now - self.home[members]).mean(axis=0)
        radius = float(np.hypot(*(now - center).T).mean())
        return float(center[0]), float(center[1]), radius

    @property
    def heads_settled(self) -> bool:
        """Whether every head is on its target (and stays there until the targets change)."""
        return not self.turning

    def _turn_heads(self, limit: float) -> None:
        """Turn the heads not yet on target by at most ``limit`` [rad] toward it."""
        # Person by person, in plain floats: after a change only two or three heads turn, and
        # numpy's per-call cost on the whole array would be several times higher.
        heads, targets = self._head_offset, self._target_list
        still_turning = []
        for i in self.turning:
            head = heads[i]
            turn = targets[i] - head
            if turn > limit:
                turn = limit
            elif turn < -limit:
                turn = -limit
            if turn:
                heads[i] = head + turn
                still_turning.append(i)
        self.turning = still_turning

    def _walk(
        self,
        dt: float,
        robot_x: float,
        robot_y: float,
        obstacle_points: Callable[[float, float], list[tuple[float, float]]],
    ) -> list[int]:
        s = self.scene
        w, h = s.room_size
        margin = self.walk_margin
        low_x, high_x, low_y, high_y = self.turn_back  # [m] walls ahead: turn back
        positions, velocities, body_yaw = self._positions, self._velocities, self._body_yaw
        everyone = s.positions.tolist()
        push_people, push_robot = 1.5 * dt, 6.0 * dt  # [m/s per m^-1] social-force gains
        push_range2 = PUSH_RANGE * PUSH_RANGE
        for i in self.walker_list:
            x, y = everyone[i]
            vx, vy = velocities[i, 0], velocities[i, 1]
            # Everyone else in index order, then the clutter (the order sums the pushes in).
            others = everyone[:i]
            others += everyone[i + 1 :]
            for cx, cy, reach2 in self.clutter_reach:
                if (x - cx) * (x - cx) + (y - cy) * (y - cy) < reach2:
                    others += obstacle_points(x, y)
                    break
            for ox, oy in others:
                dx = x - ox
                # Farther than the range along x alone: too far (dx * dx >= 1.44 exactly).
                if -PUSH_RANGE < dx < PUSH_RANGE:
                    dy = y - oy
                    d2 = dx * dx + dy * dy
                    if 1e-12 < d2 < push_range2:
                        # Social-force-like push away from whoever is within 1.2 m, stronger
                        # when closer.
                        vx += push_people * dx / d2
                        vy += push_people * dy / d2
            # People give a moving robot a wide berth: a stronger, longer-range push.
            dx, dy = x - robot_x, y - robot_y
            d2 = dx * dx + dy * dy
            if 1e-12 < d2 < 4.0:
                vx += push_robot * dx / d2
                vy += push_robot * dy / d2
            if (x < low_x and vx < 0) or (x > high_x and vx > 0):
                vx = -vx
            if (y < low_y and vy < 0) or (y > high_y and vy > 0):
                vy = -vy
            speed = math.hypot(vx, vy)
            if speed > 1e-9:
                scale = self.walker_speed[i] / speed
                vx, vy = vx * scale, vy * scale
            velocities[i, 0] = vx
            velocities[i, 1] = vy
            # Kept inside the room: min(max(., margin), size - margin), as comparisons.
            x += vx * dt
            x = margin if x < margin else x
            positions[i, 0] = w - margin if x > w - margin else x
            y += vy * dt
            y = margin if y < margin else y
            positions[i, 1] = h - margin if y > h - margin else y
            body_yaw[i] = math.atan2(vy, vx)
        return self.walker_list.copy()

    def _accommodate(
        self, dt: float, robot_x: float, robot_y: float, spot: Sequence[float] | np.ndarray
    ) -> list[int]:
        onset = self.onset
        distance = math.hypot(robot_x - spot[0], robot_y - spot[1])
        if distance >= onset and not self.shifted:
            return []
        cfg = self.config["accommodation"]
        s = self.scene
        cx, cy = self.target_center
        shift = float(cfg["max_shift"]) * (1.0 - min(1.0, distance / onset))  # [m]
        limit = float(cfg["speed"]) * dt  # [m] this step
        positions, body_yaw = s.positions, s.body_yaw
        moved = []
        self.shifted = False
        for i, hx, hy, ax, ay in self._beside(spot):
            px, py = positions[i].tolist()
            step_x, step_y = hx + shift * ax - px, hy + shift * ay - py
            # numpy's hypot (the C library's), not math.hypot: they differ in the last bit.
            dist = float(np.hypot(step_x, step_y))
            self.shifted |= px != hx or py != hy or dist > 1e-4
            if dist < 1e-4:
                continue
            if dist > limit:
                scale = limit / dist
                step_x, step_y = step_x * scale, step_y * scale
            x, y = px + step_x, py + step_y
            self._positions[i, 0] = x
            self._positions[i, 1] = y
            # Keep facing the o-space: turn by as much as the direction to its centre turned.
            body_yaw[i] += math.atan2(cy - y, cx - x) - math.atan2(cy - py, cx - px)
            moved.append(i)
        return moved

    def _beside(
        self, spot: Sequence[float] | np.ndarray
    ) -> list[tuple[int, float, float, float, float]]:
        """The two members nearest ``spot`` when at home: index, home x, y, unit vector away."""
        key = (float(spot[0]), float(spot[1]))
        beside = self._beside_cache.get(key)
        if beside is None:
            members = self.scene.target.members
            d_spot = np.hypot(*(self.home[members] - key).T)
            beside = []
            for i in members[np.argsort(d_spot)[:2]].tolist():
                away = self.home[i] - key
                away = away / max(1e-9, float(np.hypot(*away)))
                hx, hy = self.home[i].tolist()
                beside.append((i, hx, hy, float(away[0]), float(away[1])))
            self._beside_cache[key] = beside
        return beside


def _writable_floats(scene: Scene, name: str) -> memoryview[float]:
    """A memoryview of one of the scene's arrays, made C-ordered float64 first if it is not."""
    array = getattr(scene, name)
    if array.dtype != np.float64 or not array.flags.c_contiguous or not array.flags.writeable:
        # The crowd moves people in place: they need floats it can write.
        array = np.array(array, dtype=np.float64)
        setattr(scene, name, array)
    # typeshed types a view made from a buffer as of ints; this one's format is "d".
    return cast("memoryview[float]", memoryview(array))
