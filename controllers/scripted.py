"""The socially aware scripted controller: round the group at a respectful distance, then in.

It reads only the vector observation (``fjoin_env.observation``), so the same code runs on
ground truth (the oracle, the upper bound) and on perception's estimates. Each step it
re-plans from the current estimate, so a better view or a shifted group simply changes the
plan. What it does, in order of precedence:

1. **Search.** With no group in view it turns toward where the group was last seen (kept by
   dead reckoning from its own speeds in the controller's state), and once it faces that
   way and still sees nothing, right round in place; after a full turn with nothing found
   (a plant or a person hides the group) it walks about 1.5 m toward the nearest person
   seen, or ahead, round obstacles, and looks again.
2. **Go round.** Unless it is already within ``APPROACH_CONE`` of the joining spot's
   direction (seen from the o-space centre), it heads for the *safe circle* (the spot's
   radius plus ``SAFE_MARGIN``) along a tangent and follows it toward the spot's side, the
   shorter way round. It never cuts through the o-space or between members.
3. **Come in radially.** Inside the cone it drives along the ray from the centre through
   the spot, stops on the spot and turns to face the centre (the paper: move sideways to the
   -90 degree view, then forward).

Throughout, people who are not members of the target group and obstacles closer than
``AVOID_RANGE`` push the heading away (a potential field), and it slows near people.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.safety import clear_ahead
from fjoin_env import observation as O

SAFE_MARGIN = 1.0  # [m] beyond the spot's radius while going round
APPROACH_CONE = math.radians(6.0)  # [rad] off the spot's ray at which it turns inward
APPROACH_LATERAL = 0.2  # [m] off the spot's ray, close in, that still counts as on it
ARC_LOOKAHEAD = math.radians(30.0)  # [rad] along the safe circle
AVOID_RANGE = 1.1  # [m] outliers and obstacles closer than this push the heading away
MEMBER_RANGE = 0.75  # [m] members of the target group closer than this push too
AVOID_GAIN = 1.4  # strength of the push
INBOUND_RANGE = 0.85  # [m] outliers' reach on the radial run-in
PASS_CLEARANCE = 0.8  # [m] from a person beside the group to the way round outside them
SQUEEZE_GAP = 1.4  # [m] a person this close to a member leaves no way between them
MAX_WIDENING = 1.5  # [m] the way round grows at most this much to pass outside people
KEEP_SIDE_BEYOND = math.radians(120.0)  # [rad] keeps its way round while the spot is this far
STUCK_STEPS = 25  # steps barely moving before it tries the other way round
DETOUR_STEPS = 400  # [steps] at most, going round the other way
ON_SPOT = 0.05  # [m]
LEAVE_SPOT = 0.08  # [m] an arrived robot drives again once the spot is this far
ALIGNED = math.radians(3.0)  # [rad]
EXPLORE_STEPS = 30  # [steps] of walking to a new viewpoint (about 1.5 m)
EXPLORE_KEEP_AWAY = 2.0  # [m] exploring heads for people farther than this
CONTROL_DT = 0.1  # [s] the env's step, for dead reckoning
BEHIND = math.radians(150.0)  # [rad] a heading this far round is behind the robot


@dataclass
class Memory:
    """What the controller keeps between steps: the last seen o-space centre (robot frame)."""

    center: tuple[float, float] | None = None
    steps_unseen: int = 0
    search_turned: float = 0.0  # [rad] turned while searching since the last move
    explore_steps: int = 0  # > 0: moving to a new viewpoint after a fruitless full turn
    steps_stuck: int = 0  # consecutive steps barely moving while not on the spot
    arrived: bool = False  # on the spot: only turning to face the centre now
    side: float = 0.0  # which way round the group it goes: +1 counter-clockwise, -1 clockwise
    detour_steps: int = 0  # > 0: going round the other way to get out of a dead end
    detour_side: float = 0.0  # the way round while on a detour (+1 counter-clockwise)


class ScriptedJoinController:
    """Socially aware joining on the vector observation; SB3's ``predict`` signature.

    ``state`` is a list of :class:`Memory`, one per observation in the batch; pass back what
    ``predict`` returned (``None`` to start).
    """

    def __init__(
        self,
        max_speed: float = 0.6,
        max_turn_rate: float = 1.2,
        safe_margin: float = SAFE_MARGIN,
        turn_gain: float = 2.2,
        detours: bool = True,
    ) -> None:
        self.max_speed = max_speed
        self.max_turn_rate = max_turn_rate
        self.safe_margin = safe_margin
        self.turn_gain = turn_gain
        # Stuck for STUCK_STEPS, go round the other way (False: keep to the plan).
        self.detours = detours

    def predict(
        self,
        observation: np.ndarray,
        state: list[Memory] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, list[Memory]]:
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape[-1] != O.SIZE or obs.ndim not in (1, 2):
            raise ValueError(f"expected observations of {O.SIZE} values, got shape {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation contains NaN or infinite values")
        batch = obs.reshape(-1, O.SIZE)
        if state is None or len(state) != len(batch):
            state = [Memory() for _ in batch]
        if episode_start is not None:
            for i, start in enumerate(np.asarray(episode_start).reshape(-1)):
                if start:
                    state[i] = Memory()
        actions = np.stack([self._act(o, m) for o, m in zip(batch, state)])
        return (actions[0] if obs.ndim == 1 else actions), state

    # -- one observation ----------------------------------------------------------------------
    def _act(self, obs: np.ndarray, memory: Memory) -> np.ndarray:
        v, w = float(obs[O.VELOCITY.start]), float(obs[O.VELOCITY.start + 1])
        if obs[O.SPOT_KNOWN] < 0.5:
            return self._search(memory, obs, v, w)
        memory.center = (float(obs[4]), float(obs[5]))
        memory.steps_unseen = 0
        memory.search_turned, memory.explore_steps = 0.0, 0
        if memory.detour_steps > 0:
            memory.detour_steps -= 1
        forced = memory.detour_side if memory.detour_steps > 0 else 0.0
        target, final, radial = self.plan(obs, forced_side=forced, memory=memory)
        if radial:
            memory.detour_steps = 0  # round the group: the detour has done its job
        spot_heading = math.atan2(float(obs[3]), float(obs[2]))
        # Hysteresis: an estimated spot wobbles by centimetres; once on it, stay unless it
        # moves away for real.
        distance = math.hypot(*target)
        holding = memory.arrived and distance < LEAVE_SPOT
        memory.arrived = final and (distance < ON_SPOT or holding)
        if memory.arrived:
            memory.steps_stuck = 0
            if abs(spot_heading) < ALIGNED:
                return np.zeros(2, dtype=np.float32)
            return np.array([0.0, self._turn(spot_heading)], dtype=np.float32)
        direction = self._avoid(obs, target, final or radial)
        # Barely moving away from the spot for a while: a dead end, go round the other way
        # (all the way, until the run-in), or back the first way if the detour is stuck too.
        # Turning round toward a heading behind it is not being stuck: _steer keeps the way
        # it turns there, at times the long way round, which takes longer than STUCK_STEPS.
        if abs(v) >= 0.05:
            memory.steps_stuck = 0
        elif abs(direction) <= BEHIND:
            memory.steps_stuck += 1
        if self.detours and memory.steps_stuck > STUCK_STEPS and not radial:
            memory.detour_steps = 0 if memory.detour_steps > 0 else DETOUR_STEPS
            memory.detour_side = -memory.side
            memory.steps_stuck = 0
        return self._steer(direction, math.hypot(*target), final, obs)

    def _search(self, memory: Memory, obs: np.ndarray, v: float, w: float) -> np.ndarray:
        memory.steps_unseen += 1
        if memory.explore_steps > 0:
            memory.explore_steps -= 1
            return self._explore(obs)
        memory.search_turned += abs(w) * CONTROL_DT
        if memory.search_turned >= 2.0 * math.pi:
            # A full turn and no group: something in the way hides it. Move, then look again.
            memory.search_turned, memory.explore_steps = 0.0, EXPLORE_STEPS
            memory.center = None
            return self._explore(obs)
        if memory.center is None:
            return np.array([0.0, 0.6], dtype=np.float32)
        # Dead-reckon the last seen centre into the current robot frame.
        x, y = memory.center
        dth = w * CONTROL_DT
        x -= v * CONTROL_DT
        c, s = math.cos(dth), math.sin(dth)
        memory.center = (x * c + y * s, -x * s + y * c)
        bearing = math.atan2(memory.center[1], memory.center[0])
        if abs(bearing) <= 0.05:
            # Looking where the group was and not seeing it: it is not there, or too close or
            # too wide to see from here. Turn right round (correcting toward the remembered
            # bearing instead dithers about it for good).
            memory.center = None
            return np.array([0.0, 0.6], dtype=np.float32)
        return np.array([0.0, self._turn(bearing)], dtype=np.float32)

    def _explore(self, obs: np.ndarray) -> np.ndarray:
        """Walk toward the nearest person seen (groups are where people are), else ahead,
        round obstacles, to a new viewpoint."""
        people = obs[O.PEOPLE].reshape(O.N_PEOPLE, O.PERSON_FIELDS)
        far = [(math.hypot(p[0], p[1]), p[0], p[1]) for p in people if p[5] > 0.5]
        far = [f for f in far if f[0] > EXPLORE_KEEP_AWAY]
        target = (min(far)[1], min(far)[2]) if far else (1.0, 0.0)
        direction = self._avoid(obs, target, inbound=False)
        return self._steer(direction, math.hypot(*target), False, obs)

    def plan(
        self, obs: np.ndarray, forced_side: float = 0.0, memory: Memory | None = None
    ) -> tuple[tuple[float, float], bool, bool]:
        """Next point to head for (robot frame), whether it is the spot itself, and whether
        the robot is on its radial run-in. ``forced_side`` (+1 counter-clockwise, -1
        clockwise, 0 the shorter way) says which way round the group to go."""
        sx, sy = float(obs[0]), float(obs[1])
        cx, cy = float(obs[4]), float(obs[5])
        spot_r = math.hypot(sx - cx, sy - cy)
        safe_r = spot_r + self.safe_margin
        robot_r = math.hypot(cx, cy)
        robot_a = math.atan2(-cy, -cx)
        spot_a = math.atan2(sy - cy, sx - cx)
        off = math.remainder(spot_a - robot_a, 2.0 * math.pi)
        on_ray = abs(off) <= APPROACH_CONE or (
            abs(off) < math.pi / 4 and robot_r * math.sin(abs(off)) <= APPROACH_LATERAL
        )
        if on_ray and robot_r <= safe_r + 0.3:
            along = max(spot_r, robot_r - 0.45)
            if along - spot_r < 0.3:
                return (sx, sy), True, True
            return (cx + along * math.cos(spot_a), cy + along * math.sin(spot_a)), False, True
        side = 1.0 if off > 0 else -1.0
        if memory is not None:
            # Keep going round the way it started: with the spot right behind the group, the
            # shorter way flips with every centimetre of estimate.
            if memory.side and side != memory.side and abs(off) > KEEP_SIDE_BEYOND:
                side, off = memory.side, off - math.copysign(2.0 * math.pi, off)
            memory.side = side
        if forced_side and side != forced_side:
            # The way round is fixed (a detour): a fixed direction, not "the other way" of a
            # shorter way that flips as the robot passes the far side.
            side, off = forced_side, off - math.copysign(2.0 * math.pi, off)
        safe_r = self._clear_of_outliers(obs, safe_r, spot_r, robot_a, side * abs(off))
        if robot_r > safe_r + 0.05:
            reach = math.acos(min(1.0, safe_r / robot_r))
            if abs(off) <= reach:
                # The straight line to the point outside the spot clears the safe circle.
                outside = (cx + safe_r * math.cos(spot_a), cy + safe_r * math.sin(spot_a))
                return outside, False, False
            a = robot_a + side * reach
            return (cx + safe_r * math.cos(a), cy + safe_r * math.sin(a)), False, False
        a = robot_a + side * min(abs(off), ARC_LOOKAHEAD)
        return (cx + safe_r * math.cos(a), cy + safe_r * math.sin(a)), False, False

    def _clear_of_outliers(
        self, obs: np.ndarray, safe_r: float, spot_r: float, robot_a: float, arc: float
    ) -> float:
        """The radius to go round at so that the way round passes outside anyone not in the
        group who stands on it: people beside a group stand about where the safe circle runs,
        and squeezing between them and a member standing close is how the robot ends up in a
        dead end.

        ``arc`` is the signed angle still to go round (from the robot's angle about the
        centre, ``robot_a``); people outside that arc, or already clear of it, change nothing.
        """
        cx, cy = float(obs[4]), float(obs[5])
        people = obs[O.PEOPLE].reshape(O.N_PEOPLE, O.PERSON_FIELDS)
        members = [(p[0], p[1]) for p in people if p[5] > 0.5 and p[4] > 0.5]
        radius = safe_r
        for p in people:
            if p[5] < 0.5 or p[4] > 0.5:
                continue
            d = math.hypot(p[0] - cx, p[1] - cy)
            if d < spot_r + 0.2 or d > safe_r + PASS_CLEARANCE:
                continue  # at the o-space's edge (the run-in deals with it) or clear of the way
            if all(math.hypot(p[0] - mx, p[1] - my) > SQUEEZE_GAP for mx, my in members):
                continue  # the robot fits between them and the group
            along = math.remainder(math.atan2(p[1] - cy, p[0] - cx) - robot_a, 2.0 * math.pi)
            if arc * along > 0.0 and abs(along) < abs(arc):
                radius = max(radius, d + PASS_CLEARANCE)
        return min(radius, safe_r + MAX_WIDENING)

    def _avoid(self, obs: np.ndarray, target: tuple[float, float], inbound: bool) -> float:
        tx, ty = target
        dist = max(1e-6, math.hypot(tx, ty))
        gx, gy = tx / dist, ty / dist
        people = obs[O.PEOPLE].reshape(O.N_PEOPLE, O.PERSON_FIELDS)
        # Members are kept clear by the safe circle; they only push when something else (an
        # obstacle, an outlier) has pushed the robot toward them, and never on the way in.
        # On the way in, an outlier standing beside the spot may be passed closer.
        outlier_range = INBOUND_RANGE if inbound else AVOID_RANGE
        points = [(p[0], p[1], outlier_range) for p in people if p[5] > 0.5 and p[4] < 0.5]
        if not inbound:
            points += [(p[0], p[1], MEMBER_RANGE) for p in people if p[5] > 0.5 and p[4] > 0.5]
        obstacles = obs[O.OBSTACLES].reshape(O.N_OBSTACLES, O.OBSTACLE_FIELDS)
        points += [(p[0], p[1], AVOID_RANGE) for p in obstacles if p[2] > 0.5]
        for px, py, reach in points:
            d = math.hypot(px, py)
            if 1e-6 < d < reach and px > -0.3:
                push = AVOID_GAIN * (1.0 / d - 1.0 / reach)
                gx -= push * px / d
                gy -= push * py / d
        return math.atan2(gy, gx)

    def _steer(self, bearing: float, dist: float, final: bool, obs: np.ndarray) -> np.ndarray:
        speed = self.max_speed * max(0.0, math.cos(bearing)) ** 2
        if final:
            speed = min(speed, 0.9 * dist + 0.04)
        people = obs[O.PEOPLE].reshape(O.N_PEOPLE, O.PERSON_FIELDS)
        near = [math.hypot(p[0], p[1]) for p in people if p[5] > 0.5]
        if near and min(near) < 1.2:
            speed = min(speed, 0.25 + 0.35 * max(0.0, min(near) - 0.5) / 0.7)
        forward = speed / self.max_speed if abs(bearing) < math.radians(75) else 0.0
        if forward > 0.0 and not clear_ahead(obs, speed):
            forward = 0.0
        turning = float(obs[O.VELOCITY.start + 1])
        if abs(bearing) > BEHIND and turning * bearing < 0.0:
            # Behind the robot, the heading flips between +pi and -pi as it turns (a person or
            # an obstacle pushing it round is enough): keep turning the way it is turning, or it
            # turns back and forth on the spot until it gives up the way round (seed 5016).
            bearing -= math.copysign(2.0 * math.pi, bearing)
        return np.array([forward, self._turn(bearing)], dtype=np.float32)

    def _turn(self, angle: float) -> float:
        return max(-1.0, min(1.0, self.turn_gain * angle / self.max_turn_rate))
