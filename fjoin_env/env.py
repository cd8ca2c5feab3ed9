"""``fjoin/Join-v0``: a robot joins a conversing group the way a person would."""

from __future__ import annotations

import bisect
import math
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fjoin_env import observation as O
from fjoin_env.config import default_config, merge_config, validate_config
from fjoin_env.formations import viewing_angle, viewing_bin
from fjoin_env.geometry import wrap_angle
from fjoin_env.people import Crowd
from fjoin_env.physics import DiffDrive, World
from fjoin_env.scene import Scene, build_scene

if TYPE_CHECKING:  # the camera (and cv2) is imported only when an env needs one
    from fjoin_env.camera import EgoCamera
    from fjoin_env.frames import EgoFrame

OBSERVATIONS = ("oracle", "ego")
APPROACH_WINDOW = 1.0  # [m] of path over which the approach direction is measured
# The named reward terms, in the order info["rewards"] lists them.
REWARD_TERMS = ("progress", "success", "collision", "ospace_intrusion", "personal_space", "time")


class JoinEnv(gym.Env):
    """
    ## Description
    A differential-drive robot stands in a room with people talking in F-formations (Kendon):
    face-to-face, side-by-side, L-shaped, triangle (the four of Barua et al.), circle and
    semicircle, plus outliers (people alone, people near a group facing away, people walking
    past) and clutter (tables, plants, walls). The robot must walk up to its target group and
    take its place in the circle: stop on a socially correct joining spot, in the widest gap of
    the p-space ring at the members' own spacing, facing the o-space centre, without crossing
    the o-space, passing between members or bumping into anyone. As it arrives, the members
    beside the spot step aside a little to open the circle (``accommodation`` in config), and
    their o-space moves with them: the o-space intrusion is judged against the ring as they
    stand, while the joining spot stays where they make room. See ``fjoin_env.formations``
    for the layouts, the joining rule and the viewing angle.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: forward speed command (1 = ``robot.max_speed`` 0.6 m/s,
    -1 = ``robot.max_reverse_speed`` 0.2 m/s backwards) and turn-rate command (1 =
    ``robot.max_turn_rate`` 1.2 rad/s counter-clockwise). The robot reaches the commanded
    speeds within its acceleration limits (0.8 m/s^2, 3 rad/s^2). NaN, infinite or wrongly
    shaped actions raise ``ValueError``; finite values outside [-1, 1] are clipped.

    ## Observation Space
    ``observation="oracle"`` (default): a ``Box`` of 65 float32 values, what a perfect
    perception would report, in the robot frame (x forward, y left); the table is in
    ``fjoin_env.observation`` (joining spot, o-space centre and radius, formation one-hot,
    viewing-angle bin, speeds, the 5 nearest people, the 3 nearest obstacle points).
    ``observation="ego"``: a ``Dict`` with the robot camera's ``rgb`` (H x W x 3 uint8),
    ``depth`` (H x W float32, metres), ``instances`` (H x W uint8, person masks) and
    ``odometry`` (float32: x, y [m], cos, sin of yaw in the start frame, forward speed [m/s],
    turn rate [rad/s]); ``info["ego_frame"]`` carries the full ``EgoFrame`` (intrinsics, pose).

    ## Rewards
    A sum of named terms, each weighted by ``config["rewards"]`` and reported unweighted in
    ``info["rewards"]``: ``progress`` (metres gained toward the nearest joining spot),
    ``success`` (1 on success), ``collision`` (1 on contact), ``ospace_intrusion`` (1 while the
    robot's centre is inside an o-space), ``personal_space`` (people whose centre is closer than
    ``social.personal_space`` to the robot's edge) and ``time`` (1 per step).

    ## Starting State
    A scene drawn from ``config["scene"]``: 1 group by default, 0-3 outliers, 0-3 clutter items,
    in a 10 x 10 m walled room. The robot starts 2-5 m from the target group's o-space centre
    in any direction (behind the group and in the occluded 0-degree views included), facing it
    with 0.35 rad of noise, at rest.

    ## Episode End
    Terminates on success (within ``success.position_tolerance`` 0.25 m and
    ``success.heading_tolerance`` 15 deg of a joining spot of the target group, and stopped:
    speed at most 0.05 m/s and turn rate at most 0.1 rad/s) or on a collision with a person,
    an obstacle or a wall. Truncation comes from the registration: 600 steps (60 s).

    ## Info
    ``success``, ``collision``, ``stopping_distance`` (robot to the target's o-space centre, m),
    ``stopping_distance_error`` (against the nearest spot's distance to that centre, m),
    ``final_position_error`` (to the nearest spot, m), ``heading_error_deg``,
    ``approach_angle_deg`` (direction of the last metre of path against the spot's inward
    direction), ``ospace_intrusion_steps``, ``min_distance_to_people`` (centre to centre, m),
    ``personal_space_violations`` (steps with someone in personal space), ``path_length`` (m),
    ``time_s``, ``formation``, ``viewing_angle_deg`` and ``viewing_angle_bin`` (where the robot
    sees the target from now), ``target_group``, ``n_groups``, ``rewards``.

    ## Arguments
    ``render_mode``: ``None`` or ``"rgb_array"`` (top-down view; with ``render.ego`` the ego
    view beside it). ``observation``: ``"oracle"`` or ``"ego"``. ``config``: a partial nested
    dict merged into ``fjoin_env.config.default_config()``; unknown keys raise ``KeyError``.

    >>> import gymnasium as gym, fjoin_env
    >>> env = gym.make("fjoin/Join-v0", config={"scene": {"formations": ["triangle"]}})

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        render_mode: str | None = None,
        observation: str = "oracle",
        config: dict[str, Any] | None = None,
    ) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; choose one of {OBSERVATIONS}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; choose None or one of "
                f"{self.metadata['render_modes']}"
            )
        self.config = validate_config(merge_config(default_config(), config))
        self.render_mode = render_mode
        self.observation_mode = observation
        cfg = self.config
        self.max_range = float(cfg["observation"]["max_range"])
        self.dt = float(cfg["physics"]["dt"])
        self.substeps = int(cfg["physics"]["substeps"])
        self.rw = {k: float(v) for k, v in cfg["rewards"].items()}
        self.reward_weights = tuple(self.rw[k] for k in REWARD_TERMS)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.camera: EgoCamera | None = None
        if observation == "oracle":
            self.observation_space = O.vector_space(self.max_range)
        else:
            self.camera = self._make_camera()
            h, w = self.camera.intrinsics.height, self.camera.intrinsics.width
            big = np.float32(np.finfo(np.float32).max)
            self.observation_space = spaces.Dict(
                {
                    "rgb": spaces.Box(0, 255, (h, w, 3), dtype=np.uint8),
                    "depth": spaces.Box(0.0, big, (h, w), dtype=np.float32),
                    "instances": spaces.Box(0, 255, (h, w), dtype=np.uint8),
                    "odometry": spaces.Box(-big, big, (6,), dtype=np.float32),
                }
            )
        self.scene: Scene | None = None
        self.last_frame: EgoFrame | None = None

    def _make_camera(self) -> EgoCamera:
        from fjoin_env.camera import EgoCamera

        return EgoCamera(self.config["camera"])

    # -- episode ---------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"scene"}
        if unknown:
            raise KeyError(f"unknown reset options {sorted(unknown)}; known: ['scene']")
        scene = options.get("scene") or build_scene(self.config, self.np_random)
        if self.camera is not None:
            # One lighting per episode, like a room's light; the camera caches its background.
            self.camera.lighting = self.camera.sample_lighting(self.np_random)
        self._start(scene)
        return self._observe(), self._info(self._zero_rewards())

    def _start(self, scene: Scene) -> None:
        cfg = self.config
        self.scene = scene
        self.world = World(
            scene,
            float(cfg["robot"]["radius"]),
            float(cfg["robot"]["mass"]),
            float(cfg["people"]["radius"]),
        )
        self.drive = DiffDrive(
            **{
                k: float(cfg["robot"][k])
                for k in (
                    "max_speed",
                    "max_reverse_speed",
                    "max_turn_rate",
                    "max_accel",
                    "max_angular_accel",
                )
            }
        )
        self.crowd = Crowd(scene, cfg, self.np_random)
        self.robot_radius = float(cfg["robot"]["radius"])
        self.start_pose = scene.robot_start.astype(float).copy()
        x0, y0, yaw0 = (float(v) for v in scene.robot_start)
        self.pose = (x0, y0, yaw0)
        self.time_s = 0.0
        self.steps = 0
        self.trail_xy: list[tuple[float, float]] = [self.pose[:2]]
        self.trail_len: list[float] = [0.0]
        self.ospace_steps = 0
        self.personal_steps = 0
        self.collided = False
        self.succeeded = False
        self.min_people_distance = math.inf
        self._obstacle_shapes()
        self.in_target_list = [float(g == scene.target_group) for g in scene.group_of]
        self.people_index = list(range(scene.n_people))
        self._cache_constants()
        self._update_geometry()
        self.prev_spot_distance = self.spot_distance

    def _obstacle_shapes(self) -> None:
        # Plain tuples: with a handful of static obstacles, Python math beats numpy's call cost.
        self.obstacle_shapes: list[tuple[float, ...]] = []
        self.clutter_shapes: list[tuple[float, ...]] = []
        assert self.scene is not None  # set by _start
        for o in self.scene.obstacles:
            shape: tuple[float, ...]
            if o.kind == "plant":
                shape = (0.0, o.center[0], o.center[1], o.size[0])
            else:
                shape = (
                    1.0,
                    o.center[0],
                    o.center[1],
                    o.size[0] / 2.0,
                    o.size[1] / 2.0,
                    math.cos(o.yaw),
                    math.sin(o.yaw),
                )
            self.obstacle_shapes.append(shape)
            if o.kind != "wall":
                self.clutter_shapes.append(shape)

    def clutter_points(self, x: float, y: float) -> list[tuple[float, float]]:
        """Closest point of every piece of clutter (not the walls) to ``(x, y)``."""
        return self.obstacle_points(x, y, self.clutter_shapes)

    def obstacle_points(
        self, x: float, y: float, shapes: list[tuple[float, ...]] | None = None
    ) -> list[tuple[float, float]]:
        """Closest point of every obstacle's footprint to ``(x, y)`` (world frame)."""
        points = []
        hypot = math.hypot
        # Clamps written as comparisons: cheaper than min()/max() calls, and the same values.
        for shape in self.obstacle_shapes if shapes is None else shapes:
            if shape[0] == 0.0:
                _, cx, cy, r = shape
                dx, dy = x - cx, y - cy
                n = hypot(dx, dy)
                if n < 1e-9:
                    n = 1e-9
                points.append((cx + dx * r / n, cy + dy * r / n))
            else:
                _, cx, cy, hl, hw, c, s = shape
                dx, dy = x - cx, y - cy
                lx = dx * c + dy * s
                if lx > hl:
                    lx = hl
                elif lx < -hl:
                    lx = -hl
                ly = -dx * s + dy * c
                if ly > hw:
                    ly = hw
                elif ly < -hw:
                    ly = -hw
                points.append((cx + lx * c - ly * s, cy + lx * s + ly * c))
        return points

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        forward, turn = self._check_action(action)
        drive, world, dt = self.drive, self.world, self.dt
        v, w = drive.step(*drive.command(forward, turn), dt)
        world.contacts.clear()
        world.drive(v, w, dt, self.substeps)
        self.pose = x, y, _ = world.robot_pose()
        self.time_s += dt
        self.steps += 1
        # Walkers turn back at the walls by themselves; they steer round the clutter.
        moved = self.crowd.step(dt, x, y, self.nearest_spot, self.clutter_points)
        if moved:
            world.move_people(self.scene, moved)
            if self.crowd.accommodated:
                cx, cy, radius = self.crowd.target_ring()
                self.rings[self.target_ring_index] = (cx, cy, radius - self.ospace_margin)
        self._extend_trail()
        self._update_geometry()
        rewards = self._reward_terms()
        # The weighted sum term by term, in the terms' order (as sum() over the dict adds).
        w_progress, w_success, w_collision, w_ospace, w_personal, w_time = self.reward_weights
        reward = (
            w_progress * rewards["progress"]
            + w_success * rewards["success"]
            + w_collision * rewards["collision"]
            + w_ospace * rewards["ospace_intrusion"]
            + w_personal * rewards["personal_space"]
            + w_time * rewards["time"]
        )
        terminated = self.succeeded or self.collided
        return self._observe(), reward, terminated, False, self._info(rewards)

    def _check_action(self, action: Any) -> tuple[float, float]:
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            forward, turn = action.tolist()
            if math.isfinite(forward) and math.isfinite(turn):
                # Clipped into [-1, 1] by comparisons: the common case, kept cheap.
                if forward > 1.0:
                    forward = 1.0
                elif forward < -1.0:
                    forward = -1.0
                if turn > 1.0:
                    turn = 1.0
                elif turn < -1.0:
                    turn = -1.0
                return forward, turn
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be 2 numbers (forward, turn), got {action!r}") from None
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) (forward, turn), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return min(1.0, max(-1.0, float(a[0]))), min(1.0, max(-1.0, float(a[1])))

    def _extend_trail(self) -> None:
        x, y, _ = self.pose
        trail_xy = self.trail_xy
        px, py = trail_xy[-1]
        self.trail_len.append(self.trail_len[-1] + math.hypot(x - px, y - py))
        trail_xy.append((x, y))

    # -- geometry and rewards --------------------------------------------------------------------
    def _cache_constants(self) -> None:
        # Per-episode constants as plain floats: the step loop reads them thousands of times.
        assert self.scene is not None  # set by _start
        cfg, g = self.config, self.scene.target
        self.ospace_margin = float(cfg["social"]["ospace_margin"])
        self.personal_limit = float(cfg["social"]["personal_space"]) + self.robot_radius
        self.tol_position = float(cfg["success"]["position_tolerance"])
        self.tol_heading = math.radians(float(cfg["success"]["heading_tolerance"]))
        self.tol_speed = float(cfg["success"]["stop_speed"])
        self.rings = [
            (float(r.center[0]), float(r.center[1]), r.radius - self.ospace_margin)
            for r in self.scene.groups
        ]
        self.target_ring_index = self.scene.target_group  # its ring follows accommodation
        self.target_spots = [tuple(float(v) for v in spot) for spot in g.spots]
        self.target_center = cx, cy = (float(g.center[0]), float(g.center[1]))
        # Each spot's distance to the o-space centre, for the stopping-distance error.
        self.spot_radii = [math.hypot(sx - cx, sy - cy) for sx, sy, _ in self.target_spots]
        self.target_formation = g.formation
        self.target_join_yaw = float(g.join_yaw)
        self.target_slots = O.KnownGroup(g.formation, g.radius)

    def _update_geometry(self) -> None:
        """Derive, once per step, everything observations, rewards and info need."""
        x, y, yaw = self.pose
        hypot = math.hypot
        best = math.inf
        for k, (sx, sy, _) in enumerate(self.target_spots):
            d = hypot(sx - x, sy - y)
            if d < best:
                best, nearest = d, k
        self.nearest = nearest
        # (x [m], y [m], heading [rad]) of the nearest joining spot of the target group.
        self.nearest_spot = spot = self.target_spots[nearest]
        self.spot_distance = best
        self.heading_error = abs(wrap_angle(yaw - spot[2]))
        cx, cy = self.target_center
        self.center_distance = hypot(x - cx, y - cy)
        kind = self.target_formation
        self.view_angle = viewing_angle(kind, self.target_center, self.target_join_yaw, (x, y))
        self.view_bin = viewing_bin(kind, self.view_angle)
        # People relative to the robot as plain floats: for a dozen people a list comprehension
        # beats numpy's per-call cost, and the observation reads them as floats anyway.
        sqrt = math.sqrt
        assert self.scene is not None  # set by _start
        self.people_xy = people = self.scene.positions.tolist()
        self.people_distance = dist = [
            sqrt((px - x) * (px - x) + (py - y) * (py - y)) for px, py in people
        ]
        self.n_personal = 0
        if dist:
            nearest_person = min(dist)
            if nearest_person < self.min_people_distance:
                self.min_people_distance = nearest_person
            limit = self.personal_limit
            if nearest_person < limit:
                self.n_personal = sum(d < limit for d in dist)
        self.in_ospace = False
        for rx, ry, inner in self.rings:
            if hypot(x - rx, y - ry) < inner:
                self.in_ospace = True
                break
        self.collided = bool(self.world.contacts)
        self.succeeded = False
        if (
            not self.collided
            and best <= self.tol_position
            and self.heading_error <= self.tol_heading
        ):
            vx, vy, w = self.world.robot_velocity()
            self.succeeded = math.hypot(vx, vy) <= self.tol_speed and abs(w) <= 0.1

    def _zero_rewards(self) -> dict[str, float]:
        return dict.fromkeys(REWARD_TERMS, 0.0)

    def _reward_terms(self) -> dict[str, float]:
        progress = self.prev_spot_distance - self.spot_distance
        self.prev_spot_distance = self.spot_distance
        if self.in_ospace:
            self.ospace_steps += 1
        if self.n_personal:
            self.personal_steps += 1
        return {
            "progress": progress,
            "success": float(self.succeeded),
            "collision": float(self.collided),
            "ospace_intrusion": float(self.in_ospace),
            "personal_space": float(self.n_personal),
            "time": 1.0,
        }

    # -- observation and info --------------------------------------------------------------------
    def _observe(self) -> Any:
        if self.observation_mode == "ego":
            return self._observe_ego()
        return self.oracle_vector()

    def oracle_vector(self) -> np.ndarray:
        """The ground-truth vector observation (layout in ``fjoin_env.observation``)."""
        x, y, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        spot_x, spot_y, spot_yaw = self.nearest_spot
        sx, sy = spot_x - x, spot_y - y
        cx, cy = self.target_center[0] - x, self.target_center[1] - y
        group = self.target_slots.values(
            (sx * c + sy * s, -sx * s + sy * c),
            wrap_angle(spot_yaw - yaw),
            (cx * c + cy * s, -cx * s + cy * c),
            self.view_bin,
            self.view_angle,
        )
        people = []
        dist = self.people_distance
        if dist:
            xy = self.people_xy
            assert self.scene is not None  # people are seen only after reset()
            body = self.scene.body_yaw.tolist()
            member = self.in_target_list
            order = sorted(self.people_index, key=dist.__getitem__)
            for i in order[: O.N_PEOPLE]:
                px, py = xy[i]
                dx, dy = px - x, py - y
                people.append((dx * c + dy * s, -dx * s + dy * c, body[i] - yaw, member[i]))
        points = []
        for px, py in self.obstacle_points(x, y):
            dx, dy = px - x, py - y
            points.append((dx * dx + dy * dy, dx * c + dy * s, -dx * s + dy * c))
        points.sort()
        obstacles = [(lx, ly) for _, lx, ly in points[: O.N_OBSTACLES]]
        speed = (self.drive.v, self.drive.w)
        return O.encode_values(group, speed, people, obstacles, self.max_range)

    def _observe_ego(self) -> dict[str, np.ndarray]:
        assert self.camera is not None and self.scene is not None  # ego envs make one in __init__
        frame = self.camera.render(self.scene, self.pose, self.time_s, self.np_random)
        self.last_frame = frame
        x0, y0, yaw0 = self.start_pose
        dx, dy = self.pose[0] - x0, self.pose[1] - y0
        c, s = math.cos(yaw0), math.sin(yaw0)
        rel_yaw = self.pose[2] - yaw0
        odometry = np.array(
            [
                dx * c + dy * s,
                -dx * s + dy * c,
                math.cos(rel_yaw),
                math.sin(rel_yaw),
                self.drive.v,
                self.drive.w,
            ],
            dtype=np.float32,
        )
        return {
            "rgb": frame.rgb,
            "depth": frame.depth,
            "instances": frame.instances,
            "odometry": odometry,
        }

    def approach_angle_deg(self) -> float:
        """Angle [deg] between the last metre of path and the nearest spot's inward direction."""
        total = self.trail_len[-1]
        if total < 1e-6:
            return float("nan")
        i = max(0, bisect.bisect_right(self.trail_len, total - APPROACH_WINDOW) - 1)
        x0, y0 = self.trail_xy[i]
        x1, y1 = self.trail_xy[-1]
        if math.hypot(x1 - x0, y1 - y0) < 1e-6:
            return float("nan")
        travel = math.atan2(y1 - y0, x1 - x0)
        return abs(math.degrees(wrap_angle(travel - self.nearest_spot[2])))

    def _info(self, rewards: dict[str, float]) -> dict[str, Any]:
        assert self.scene is not None  # set by _start
        info = {
            "success": self.succeeded,
            "collision": self.collided,
            "stopping_distance": self.center_distance,
            "stopping_distance_error": abs(self.center_distance - self.spot_radii[self.nearest]),
            "final_position_error": self.spot_distance,
            "heading_error_deg": math.degrees(self.heading_error),
            "approach_angle_deg": self.approach_angle_deg(),
            "ospace_intrusion_steps": self.ospace_steps,
            "min_distance_to_people": self.min_people_distance,
            "personal_space_violations": self.personal_steps,
            "path_length": self.trail_len[-1],
            "time_s": self.time_s,
            "formation": self.target_formation,
            "viewing_angle_deg": self.view_angle,
            "viewing_angle_bin": self.view_bin,
            "target_group": self.scene.target_group,
            "n_groups": len(self.scene.groups),
            "rewards": rewards,
        }
        if self.last_frame is not None and self.observation_mode == "ego":
            info["ego_frame"] = self.last_frame
        return info

    # -- rendering -------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.scene is None:
            raise RuntimeError("call reset() before render()")
        from fjoin_env.topdown import draw_topdown

        fov = None
        if self.camera is not None:
            fov = self.camera.horizontal_fov
        view = draw_topdown(
            self.scene, self.pose, self.trail_xy, int(self.config["render"]["size"]), fov=fov
        )
        if self.config["render"]["ego"]:
            from fjoin_env.topdown import beside

            if self.camera is None:
                self.camera = self._make_camera()
            frame = (
                self.last_frame
                if self.observation_mode == "ego"
                else self.camera.render(
                    self.scene, self.pose, self.time_s, np.random.default_rng(self.steps)
                )
            )
            assert frame is not None  # an ego env's reset() rendered one
            view = beside(view, frame.rgb)
        return view
