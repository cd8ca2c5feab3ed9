"""``PerceptionObservation``: the ego view turned into the oracle's vector, by perception.

A Gymnasium wrapper around ``fjoin/Join-v0`` with ``observation="ego"``. Each step it runs
the :class:`~perception.perceiver.Perceiver` on the camera frame and fills the vector layout
of :mod:`fjoin_env.observation` from its estimates, so a policy trained or written for the
oracle runs unchanged on perception, and the cost of perception can be measured.

The camera sees 69 degrees; a robot walking round a group looks away from it. So the wrapper
keeps a *map* in the odometry frame (the env's ``odometry``: the robot's start pose):

* **People tracks.** Each frame's person estimates are matched to tracks (nearest, within
  ``match_gate``) and blended in (``blend``); unmatched estimates start tracks. A track the
  camera looks at but no longer finds for ``forget_s`` is dropped (``member_forget_s`` for
  members of the target group, who stand still); out of view it is kept (the robot may be
  turning or backing toward that person) for ``OUT_OF_VIEW_FORGET_S``, and a member of the
  target group for ``member_out_of_view_s`` (default ``None``: as long as it stays out of
  view; with the former rule, forgotten after 30 s like anyone else, a circle member was
  driven into at seed 13004). Someone walking (below) is elsewhere soon after the camera
  last saw them: not seen for ``walker_forget_s``, they are dropped (``None``: kept like
  anyone else, the rule PPO policy files up to version 4 were trained behind). A PPO policy
  file records the options it was trained behind (:func:`resolved_options`).
* **Groups** come from the world-frame group detector run on all tracks, so members seen
  from earlier viewpoints still count, except people walking (a track that moved faster than
  ``WALKING_SPEED`` over its last ``SPEED_WINDOW_S``: a conversation stands still, and a
  passer-by facing the group would otherwise join its ring); the target group is the one
  nearest the previous target's centre (the nearest well-seen group at first). While the
  detector puts none of the target's members in a group but tracks them all, the target is
  kept as last found, for at most ``target_hold_s`` (``None``: as long as that lasts; 0: not
  kept, as PPO policy files up to version 5 were trained behind).
* **A pair's shape**, for its o-space centre (:func:`perception.ospace.ospace_center`): side
  by side while the members' facings are at most ``side_by_side_within_deg`` apart (45: as
  PPO policy files up to version 6 were trained behind, ``recognise``'s rule).
* **Centre and spot** of the target group are smoothed over frames, the more the closer the
  robot is to its spot (it sees less of the group there); while every member is in the frame
  a new estimate keeps at least ``settled_blend`` of the weight it has far off (0: frozen on
  the spot, as PPO policy files up to version 5 were trained behind).
* **Spots looked at**: a candidate joining spot the camera sees taken (its depth is someone
  standing there: a member perception had missed) is ruled out for ``TAKEN_MEMORY_S``; one
  it has seen free (it saw past it) is preferred over one it has never looked at.
* **Ghosts**: a person whose estimated distance disagrees with the depth of their own mask
  pixels (keypoints on an occluder in front of them) is not tracked in that frame.
* **Obstacles**: depth pixels above the floor that are not on a detected person, as ground
  points, kept for ``obstacle_memory_s``.

The vector's confidence slot is the target group's mean member confidence times how recently
it was seen; its "spot known" slot is 0 until a group has been found.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

from fjoin_env import observation as O
from fjoin_env.formations import (
    INTIMATE_SPACE,
    SPOT_MARGIN,
    joining_spots,
    recognise,
    ring_radius,
    viewing_angle,
    viewing_bin,
)
from perception.ground import CameraMount
from perception.groups import DetectedGroup, GroupParams, detect
from perception.options import OPTIONS, check_options
from perception.ospace import SIDE_BY_SIDE_WITHIN_DEG, absorb, ospace_center
from perception.perceiver import Perceiver, SceneEstimate

if TYPE_CHECKING:
    from fjoin_env.env import JoinEnv

OBSTACLE_STRIDE = 8  # [px] depth sub-sampling for obstacle points
OBSTACLE_MIN_HEIGHT = 0.12  # [m] above the floor
OBSTACLE_MAX_HEIGHT = 2.2  # [m]
OBSTACLE_CELL = 0.2  # [m] obstacle points are kept one per cell of this size
BODY_OF_TRACK = 0.7  # [m] a person's pixels this close to a track are that track's body (arms too)
MASK_STRIDE = 4  # [px] person-mask sub-sampling for the depth check
MASK_MIN_PIXELS = 6  # sub-sampled mask pixels a depth check needs
MASK_DEPTH_TOLERANCE = 0.5  # [m] estimated distance against the person's own pixels' depth
OUT_OF_VIEW_FORGET_S = 30.0  # [s] a person out of view is forgotten after this long
VIEW_MARGIN = math.radians(5.0)  # [rad] inside the field of view's edge, a person is in view
VIEW_RANGE = (0.6, 7.0)  # [m] distances at which a person in the field of view is detected
CONFIRM_SEEN = 3  # a track counts once seen in this many frames (ghost detections do not)
MERGE_DISTANCE = 0.35  # [m] tracks closer than this are merged
CANDIDATE_GAP_TOLERANCE = math.radians(10.0)  # [rad] gaps this close to the widest are spots
SPOT_PROBE_HEIGHT = 0.9  # [m] a spot is looked at at a standing person's waist
SPOT_PROBE_MARGIN = 0.3  # [m] depth within this of the spot's: someone stands there
SPOT_FREE_CELL = 0.1  # [m] places seen free are remembered this far apart
OCCLUDED_MARGIN = 0.5  # [m] depth this much nearer than a person: something hides them
TAKEN_MEMORY_S = 10.0  # [s] a spot seen taken stays ruled out this long
CENTER_BLEND = 0.2  # weight of a new o-space centre estimate in the smoothed one
SPOT_BLEND = 0.25  # weight of a new joining-spot estimate, far from the spot
SPOT_LOCK_DISTANCE = 2.0  # [m] closer than this, new estimates move the spot ever less
SPOT_JUMP = 0.5  # [m] a new estimate this far from the spot is a different place
SPOT_CONFIRM = 5  # frames in a row a different place must be seen before the spot moves
SPOT_INSIST = 90  # frames in a row after which it moves even away from a spot seen free
SPOT_INSIDE_MARGIN = 0.3  # [m] a spot this far inside the group's ring is in its o-space
# [m/s] a track faster than this is walking, not in a conversation: walkers go 0.5-1.1 m/s,
# members who step aside for the robot at most 0.2 m/s for under a second
WALKING_SPEED = 0.3
SPEED_WINDOW_S = 1.0  # [s] speeds are displacements over this long: a frame's position is
# off by about 5 cm, which over one 0.1 s step alone would read as 0.5 m/s


def _instances_of_poses(instances: np.ndarray, poses: list) -> np.ndarray:
    """Person-mask labels under the confident keypoints of ``poses`` (0, no person, left out)."""
    h, w = instances.shape
    labels = []
    for p in poses:
        kp = p.keypoints[np.isfinite(p.keypoints).all(axis=1) & (p.keypoints[:, 2] > 0.2)]
        if not len(kp):
            continue
        u = np.clip(kp[:, 0].astype(int), 0, w - 1)
        v = np.clip(kp[:, 1].astype(int), 0, h - 1)
        under = instances[v, u]
        under = under[under > 0]
        if under.size:
            labels.append(int(np.bincount(under).argmax()))
    return np.unique(np.array(labels, dtype=instances.dtype))


def resolved_options(options: Mapping[str, Any] | None = None) -> dict[str, float | None]:
    """Every option of :data:`OPTIONS`: ``options`` (checked) over the wrapper's defaults, so
    that a record of the perception a policy was trained behind does not depend on what the
    defaults are when it is read."""
    parameters = inspect.signature(PerceptionObservation.__init__).parameters
    return {**{name: parameters[name].default for name in OPTIONS}, **check_options(options or {})}


@dataclass
class Track:
    """A person in the odometry frame."""

    xy: np.ndarray
    yaw: float
    confidence: float
    last_seen: float  # [s]
    seen: int = 1
    missed: float = 0.0  # [s] in the camera's view but not detected, since last seen
    member: bool = False  # has been a member of the target group
    speed: float = 0.0  # [m/s] over the last complete SPEED_WINDOW_S

    def __post_init__(self) -> None:
        # Where it was at anchor_s: its speed is the displacement since.
        self.anchor_xy, self.anchor_s = self.xy.copy(), self.last_seen

    def update_speed(self, time_s: float) -> None:
        elapsed = time_s - self.anchor_s
        if elapsed >= SPEED_WINDOW_S - 1e-9:
            self.speed = float(np.hypot(*(self.xy - self.anchor_xy))) / elapsed
            self.anchor_xy, self.anchor_s = self.xy.copy(), time_s


class PerceptionObservation(gym.Wrapper):
    """Perception in the loop: ego frames in, oracle-layout vectors out."""

    def __init__(
        self,
        env: gym.Env,
        perceiver: Perceiver | None = None,
        match_gate: float = 0.6,
        blend: float = 0.4,
        forget_s: float = 3.0,
        member_forget_s: float = 30.0,
        obstacle_memory_s: float = 4.0,
        group_params: GroupParams | None = None,
        member_out_of_view_s: float | None = None,
        walker_forget_s: float | None = 2.0,
        settled_blend: float = 0.3,
        target_hold_s: float | None = None,
        side_by_side_within_deg: float = SIDE_BY_SIDE_WITHIN_DEG,
    ) -> None:
        super().__init__(env)
        check_options(
            {
                "match_gate": match_gate,
                "blend": blend,
                "forget_s": forget_s,
                "member_forget_s": member_forget_s,
                "obstacle_memory_s": obstacle_memory_s,
                "member_out_of_view_s": member_out_of_view_s,
                "walker_forget_s": walker_forget_s,
                "settled_blend": settled_blend,
                "target_hold_s": target_hold_s,
                "side_by_side_within_deg": side_by_side_within_deg,
            }
        )
        base = cast("JoinEnv", env.unwrapped)
        if getattr(base, "observation_mode", None) != "ego":
            raise ValueError("PerceptionObservation wraps fjoin/Join-v0 with observation='ego'")
        camera = base.camera
        assert camera is not None  # an ego env makes its camera in __init__
        self.perceiver = perceiver or Perceiver(
            camera.intrinsics,
            CameraMount.from_camera_config(base.config["camera"]),
            robot_radius=float(base.config["robot"]["radius"]),
        )
        self.half_fov = math.atan2(camera.intrinsics.width / 2.0, camera.intrinsics.fx)
        self.max_range = float(base.config["observation"]["max_range"])
        self.dt = float(base.config["physics"]["dt"])
        self.match_gate = match_gate
        self.blend = blend
        self.forget_s = forget_s
        self.member_forget_s = member_forget_s
        self.obstacle_memory_s = obstacle_memory_s
        self.member_out_of_view_s = member_out_of_view_s
        self.walker_forget_s = walker_forget_s
        self.settled_blend = settled_blend
        self.target_hold_s = target_hold_s
        self.side_by_side_within_deg = side_by_side_within_deg
        self.group_params = group_params or GroupParams()
        self.observation_space = O.vector_space(self.max_range)
        self.rng = np.random.default_rng(0)

    # -- Gymnasium -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        # The detector's noise comes from its own generator, seeded from the env's, so the
        # same seed gives the same detections.
        self.rng = np.random.default_rng(self.env.unwrapped.np_random.integers(2**63))
        self.tracks: list[Track] = []
        self.obstacles: dict[tuple[int, int], tuple[float, float, float]] = {}
        self.target_center: np.ndarray | None = None
        self.target_members: set[int] = set()
        self.members_in_frame = False  # every member of the target group seen this frame
        self.target_found_s = 0.0  # [s] when the detector last found the target group
        self.spot: np.ndarray | None = None
        self.candidate: np.ndarray | None = None  # a far new spot estimate being confirmed
        self.candidate_frames = 0
        # Places the camera looked at: spots seen free (it saw past them) or taken (someone
        # stands there), in the odometry frame.
        self.seen_free: list[np.ndarray] = []
        self.seen_taken: list[tuple[np.ndarray, float]] = []
        self.time_s = 0.0
        self.last_estimate: SceneEstimate | None = None
        self.last_group: O.GroupEstimate | None = None  # the target group the vector describes
        return self._observe(obs, info), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.time_s += self.dt
        return self._observe(obs, info), reward, terminated, truncated, info

    # -- perception and the map ------------------------------------------------------------
    def _observe(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        frame = info["ego_frame"]
        odo = obs["odometry"].astype(float)
        pose = (odo[0], odo[1], math.atan2(odo[3], odo[2]))
        estimate = self.perceiver.perceive(frame, self.rng)
        self.last_estimate = estimate
        self._pose_xy = np.array(pose[:2])
        self._update_tracks(estimate, pose, self._placed_right(estimate, frame), frame)
        self._update_obstacles(frame, estimate, pose)
        group = self._target_group()
        return self._vector(group, pose, (float(odo[4]), float(odo[5])), frame)

    def _placed_right(self, estimate: SceneEstimate, frame: Any) -> list[bool]:
        """Whether each person's estimated distance agrees with their own pixels' depth.

        A person half hidden behind another can have keypoints on the occluder's pixels, and
        then a position between the two (in a circle: a ghost in the o-space). Their person
        mask's median depth says how far they really are.
        """
        instances = np.asarray(frame.instances)
        labels = instances[::MASK_STRIDE, ::MASK_STRIDE]
        depth = np.asarray(frame.depth)[::MASK_STRIDE, ::MASK_STRIDE]
        origin = self.perceiver.projector.origin
        forward = self.perceiver.projector.rot[2]  # the optical axis in the robot frame
        verdicts = []
        for person in estimate.people:
            label = _instances_of_poses(instances, [person.pose])
            if label.size == 0:
                verdicts.append(True)  # nothing to check against
                continue
            d = depth[labels == label[0]]
            d = d[d > 0.05]
            if d.size < MASK_MIN_PIXELS:
                verdicts.append(True)
                continue
            # Depth is along the optical axis: compare the estimate's own (at camera height).
            along = (person.position[0] - origin[0]) * forward[0]
            along += (person.position[1] - origin[1]) * forward[1]
            verdicts.append(abs(along - float(np.median(d))) < MASK_DEPTH_TOLERANCE)
        return verdicts

    def _update_tracks(
        self,
        estimate: SceneEstimate,
        pose: tuple[float, float, float],
        placed: list[bool],
        frame: Any,
    ) -> None:
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        used: set[int] = set()
        for person, right in zip(estimate.people, placed):
            if not right:
                continue
            px, py = person.position
            xy = np.array([x + c * px - s * py, y + s * px + c * py])
            world_yaw = person.yaw + yaw
            best, best_d = None, self.match_gate
            for k, track in enumerate(self.tracks):
                d = float(np.hypot(*(track.xy - xy)))
                if k not in used and d < best_d:
                    best, best_d = k, d
            if best is None:
                self.tracks.append(Track(xy, world_yaw, person.confidence, self.time_s))
                used.add(len(self.tracks) - 1)
                continue
            t = self.tracks[best]
            a = self.blend
            t.xy = (1 - a) * t.xy + a * xy
            # A person seen from behind or half out of view gives a poor orientation: such a
            # pose's low confidence moves the track's facing less.
            a = self.blend * min(1.0, person.confidence / 0.7)
            t.yaw = math.atan2(
                (1 - a) * math.sin(t.yaw) + a * math.sin(world_yaw),
                (1 - a) * math.cos(t.yaw) + a * math.cos(world_yaw),
            )
            t.confidence = max(t.confidence * 0.9, person.confidence)
            t.last_seen = self.time_s
            t.seen += 1
            t.missed = 0.0
            t.update_speed(self.time_s)
            used.add(best)
        for k, t in enumerate(self.tracks):
            if k not in used and self._in_view(t.xy, pose, frame):
                t.missed += self.dt
        keep: list[int] = []
        for k, t in enumerate(self.tracks):
            if t.seen < CONFIRM_SEEN and self.time_s - t.last_seen > self.dt * CONFIRM_SEEN * 2:
                continue  # a ghost detection
            # Only looking where someone was and not finding them says they left: someone
            # behind the robot is kept (it may be about to drive into them).
            limit = self.member_forget_s if t.member else self.forget_s
            if t.missed > limit or self.time_s - t.last_seen > self._out_of_view_limit(t):
                continue
            # Two tracks closer than two people can stand are one person seen twice.
            twin = next(
                (j for j in keep if np.hypot(*(self.tracks[j].xy - t.xy)) < MERGE_DISTANCE), None
            )
            if twin is None:
                keep.append(k)
            elif t.seen > self.tracks[twin].seen:
                keep[keep.index(twin)] = k
        self.target_members = {keep.index(k) for k in self.target_members if k in keep}
        self.tracks = [self.tracks[k] for k in keep]

    def _out_of_view_limit(self, track: Track) -> float:
        """How long [s] ``track`` is kept while the camera does not look at it."""
        if not track.member:
            limit = OUT_OF_VIEW_FORGET_S
        else:
            # Members stand in their conversation: one out of view is still there however
            # long the robot has looked elsewhere (unless the options say otherwise).
            limit = math.inf if self.member_out_of_view_s is None else self.member_out_of_view_s
        if self.walker_forget_s is not None and track.speed > WALKING_SPEED:
            # Someone walking has moved on: a phantom at their last position pushes joining
            # spots outward and blocks the way (seed 156: one left 0.6 m from the spot,
            # nearer than the camera detects anyone, so never seen missing).
            return min(limit, self.walker_forget_s)
        return limit

    def _in_view(self, xy: np.ndarray, pose: tuple[float, float, float], frame: Any) -> bool:
        """Whether the camera should see someone standing at ``xy``: in its field of view,
        in range, and not behind something nearer (a member hidden behind another is not
        gone)."""
        x, y, yaw = pose
        dx, dy = float(xy[0]) - x, float(xy[1]) - y
        bearing = abs(math.remainder(math.atan2(dy, dx) - yaw, 2.0 * math.pi))
        if bearing >= self.half_fov - VIEW_MARGIN:
            return False
        if not VIEW_RANGE[0] < math.hypot(dx, dy) < VIEW_RANGE[1]:
            return False
        seen = self._depth_at(xy, pose, frame)
        if seen is None:
            return False
        depth, distance = seen
        return not (0.05 < depth < distance - OCCLUDED_MARGIN)

    def _depth_at(
        self, xy: np.ndarray, pose: tuple[float, float, float], frame: Any
    ) -> tuple[float, float] | None:
        """The frame's depth at the pixel showing ``xy`` (odometry frame) at waist height, and
        that point's own camera depth [m]; None if the camera does not look there."""
        x, y, yaw = pose
        dx, dy = float(xy[0]) - x, float(xy[1]) - y
        c, s = math.cos(yaw), math.sin(yaw)
        projector = self.perceiver.projector
        k = projector.intrinsics
        point = np.array([dx * c + dy * s, -dx * s + dy * c, SPOT_PROBE_HEIGHT])
        cam = projector.rot @ (point - projector.origin)
        if cam[2] < 0.3:
            return None
        u, v = k.fx * cam[0] / cam[2] + k.cx, k.fy * cam[1] / cam[2] + k.cy
        if not (0 <= u < k.width and 0 <= v < k.height):
            return None
        return float(frame.depth[int(v), int(u)]), float(cam[2])

    def _update_obstacles(
        self, frame: Any, estimate: SceneEstimate, pose: tuple[float, float, float]
    ) -> None:
        depth = frame.depth[::OBSTACLE_STRIDE, ::OBSTACLE_STRIDE]
        instances = np.asarray(frame.instances)
        h, w = depth.shape
        vv, uu = np.mgrid[0:h, 0:w]
        uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(float) * OBSTACLE_STRIDE + 0.5
        d = depth.ravel().astype(float)
        keep = d > 0.05
        # Pixels of a person perception tracks are that person, not an obstacle: the person
        # masks say which pixels, the pose's keypoints which mask. A person seen but not
        # detected stays an obstacle, so nobody is invisible to the map.
        labels = instances[::OBSTACLE_STRIDE, ::OBSTACLE_STRIDE].ravel()
        tracked = _instances_of_poses(instances, estimate.detections.poses)
        if tracked.size:
            keep &= ~np.isin(labels, tracked)
        points = self.perceiver.projector.with_depth(uv[keep], d[keep])
        tall = (points[:, 2] > OBSTACLE_MIN_HEIGHT) & (points[:, 2] < OBSTACLE_MAX_HEIGHT)
        on_person = labels[keep][tall] > 0
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        local = points[tall, :2]
        ox = x + c * local[:, 0] - s * local[:, 1]
        oy = y + s * local[:, 0] + c * local[:, 1]
        if self.tracks and on_person.any():
            # Close up the camera sees a member's body but not enough of it for a pose: a
            # person's pixels beside a track are that tracked person, not an obstacle.
            everyone = np.array([t.xy for t in self.tracks])
            gap = np.hypot(
                ox[:, None] - everyone[None, :, 0], oy[:, None] - everyone[None, :, 1]
            ).min(axis=1)
            mine = ~(on_person & (gap < BODY_OF_TRACK))
            ox, oy = ox[mine], oy[mine]
        cells = np.floor(np.stack([ox, oy], 1) / OBSTACLE_CELL).astype(int)
        # One point per cell, the last one seen there (as a dict update in order would keep).
        _, last = np.unique(cells[::-1], axis=0, return_index=True)
        last = len(cells) - 1 - last
        for (i, j), px, py in zip(cells[last].tolist(), ox[last].tolist(), oy[last].tolist()):
            self.obstacles[(i, j)] = (px, py, self.time_s)
        old = [k for k, v in self.obstacles.items() if self.time_s - v[2] > self.obstacle_memory_s]
        for k in old:
            del self.obstacles[k]

    def _target_group(self) -> dict[str, Any] | None:
        confirmed = [
            k
            for k, t in enumerate(self.tracks)
            if t.seen >= CONFIRM_SEEN and t.speed <= WALKING_SPEED
        ]
        if len(confirmed) < 2:
            return None
        xy_all = np.array([t.xy for t in self.tracks])
        yaw_all = np.array([t.yaw for t in self.tracks])
        found = detect(
            xy_all[confirmed, 0], xy_all[confirmed, 1], yaw_all[confirmed], self.group_params
        )
        held = self._held_target(confirmed, found.groups)
        if held is None:
            self.target_found_s = self.time_s
        else:
            found.groups.append(held)
        if not found.groups:
            return None
        for g in found.groups:
            g.members = np.array([confirmed[m] for m in g.members])
        xy, yaw = xy_all, yaw_all
        conf = np.array([t.confidence for t in self.tracks])
        if self.target_center is not None:
            k = int(np.argmin([np.hypot(*(g.center - self.target_center)) for g in found.groups]))
        else:
            return_k = [i for i, g in enumerate(found.groups) if conf[g.members].mean() >= 0.4]
            candidates = return_k or list(range(len(found.groups)))
            origin = self._pose_xy
            k = min(candidates, key=lambda i: float(np.hypot(*(found.groups[i].center - origin))))
        g = found.groups[k]
        grouped = {int(m) for grp in found.groups for m in grp.members}
        others = [[int(m) for m in grp.members] for i, grp in enumerate(found.groups) if i != k]
        others += [[m] for m in confirmed if m not in grouped]
        members = absorb(xy, yaw, [int(m) for m in g.members], others, self.side_by_side_within_deg)
        center = ospace_center(
            xy[members],
            yaw[members],
            np.asarray(g.center, dtype=float),
            self.side_by_side_within_deg,
        )
        self.members_in_frame = all(self.tracks[m].last_seen >= self.time_s for m in members)
        if self.target_center is not None and np.hypot(*(center - self.target_center)) < 1.0:
            # One frame's centre is noisy (it rests on estimated orientations): smooth it, and
            # the more, the closer the robot is to its spot (it sees less of the group there).
            weight = CENTER_BLEND * self._closeness()
            center = (1 - weight) * self.target_center + weight * center
        self.target_center = center
        self.target_members = set(members)
        for m in members:
            self.tracks[m].member = True
        last = max(self.tracks[m].last_seen for m in members)
        fresh = math.exp(-max(0.0, self.time_s - last) / 10.0)
        return {
            "center": self.target_center,
            "xy": xy[members],
            "yaw": yaw[members],
            "confidence": float(conf[members].mean()) * fresh,
            "members": members,
        }

    def _held_target(
        self, confirmed: list[int], groups: list[DetectedGroup]
    ) -> DetectedGroup | None:
        """The target group as last found (indices into ``confirmed``), while the detector
        puts none of its members in any group but every one of them is still tracked, for at
        most ``target_hold_s``.

        From close by, a side-by-side pair's facings look parallel and vote for no shared
        space: on its spot the robot lost the pair for 10 s, and its search walked into them
        (seed 5103).
        """
        members = self.target_members
        if self.target_center is None or len(members) < 2 or not members <= set(confirmed):
            return None
        if (
            self.target_hold_s is not None
            and self.time_s - self.target_found_s >= self.target_hold_s
        ):
            return None
        if any(members & {confirmed[i] for i in g.members} for g in groups):
            return None
        rows = np.array(sorted(confirmed.index(m) for m in members))
        center = np.asarray(self.target_center, dtype=float)
        return DetectedGroup(members=rows, center=center, radius=0.0, cost=0.0)  # not scored

    def _clear_of_everyone(self, spots: np.ndarray, center: np.ndarray) -> np.ndarray:
        """Push spots outward until clear of every tracked person, not only the members found
        (a member perception missed must not end up beside the robot)."""
        robot_r = float(cast("JoinEnv", self.env.unwrapped).config["robot"]["radius"])
        clearance = robot_r + INTIMATE_SPACE + SPOT_MARGIN
        everyone = np.array([t.xy for t in self.tracks]).reshape(-1, 2)
        out = spots.copy()
        for k, (sx, sy, _) in enumerate(spots):
            outward = np.array([sx - center[0], sy - center[1]])
            outward /= max(1e-9, float(np.hypot(*outward)))
            xy = np.array([sx, sy])
            for _ in range(20):  # at most a metre further out
                if len(everyone) == 0 or np.hypot(*(everyone - xy).T).min() >= clearance:
                    break
                xy = xy + 0.05 * outward
            out[k, :2] = xy
        return out

    def _closeness(self) -> float:
        """1 far from the chosen spot, falling to 0 on it; to ``settled_blend`` on it while
        every member is in this frame.

        Near the spot the camera sees little of the group, so estimates there move the centre
        and the spot ever less. Frozen, though, they keep the error they had when the robot
        came close (an L-shaped pair's centre 0.2 m off, its members tracked to 5 cm), so a
        frame that shows every member still counts for a share.
        """
        if self.spot is None:
            return 1.0
        near = min(1.0, float(np.hypot(*(self._pose_xy - self.spot))) / SPOT_LOCK_DISTANCE)
        return max(near, self.settled_blend) if self.members_in_frame else near

    def _smoothed_spot(
        self,
        spots: np.ndarray,
        center: np.ndarray,
        robot_xy: tuple[float, float],
        ring: float,
    ) -> np.ndarray:
        """The spot to report: the estimate nearest the one chosen before, blended into it.

        Close to the spot the camera sees little of the group, so the closer the robot is,
        the less a new estimate moves the spot it is heading for. ``ring`` is the members'
        mean distance from ``center`` [m].
        """
        if self.spot is None:
            d = np.hypot(spots[:, 0] - robot_xy[0], spots[:, 1] - robot_xy[1])
            self.spot = spots[int(np.argmin(d)), :2].copy()
            return spots[int(np.argmin(d))]
        d = np.hypot(spots[:, 0] - self.spot[0], spots[:, 1] - self.spot[1])
        new = spots[int(np.argmin(d)), :2]
        weight = SPOT_BLEND * self._closeness()
        if float(d.min()) > SPOT_JUMP:
            # The estimate moved far: a wrong first view, or a gap that only now shows. Move
            # there once the new place has been seen in SPOT_CONFIRM frames in a row, and not
            # from a spot the camera saw free to one it never looked at (a gap seen from the
            # far side of a circle is often a member hidden behind the others) unless the new
            # place persists for SPOT_INSIST frames (a gap behind the group, which the camera
            # cannot look at from the spot it stands on), nor from a spot inside the group's
            # ring as it is estimated now.
            same = self.candidate is not None and np.hypot(*(new - self.candidate)) < SPOT_JUMP
            self.candidate_frames = self.candidate_frames + 1 if same else 1
            self.candidate = new.copy()
            stay = (
                self._seen_free(self.spot)
                and not self._seen_taken(self.spot)
                and not self._seen_free(new)
                and not self._inside_ring(center, ring)
            )
            if self.candidate_frames < SPOT_CONFIRM or (
                stay and self.candidate_frames < SPOT_INSIST
            ):
                new, weight = self.spot, 0.0
            else:
                weight, self.candidate, self.candidate_frames = 1.0, None, 0
        else:
            self.candidate, self.candidate_frames = None, 0
        self.spot = (1 - weight) * self.spot + weight * new
        heading = math.atan2(center[1] - self.spot[1], center[0] - self.spot[0])
        return np.array([self.spot[0], self.spot[1], heading])

    def _inside_ring(self, center: np.ndarray, ring: float) -> bool:
        """Whether the spot chosen before lies inside the o-space as the group is estimated
        now: more than ``SPOT_INSIDE_MARGIN`` nearer ``center`` than the members' mean
        distance from it, ``ring`` (not the candidates' own: a candidate pushed clear of
        someone lies further out).

        A spot is seen free where nobody stands, and nobody stands in an o-space: the first
        view of a circle of six found two of its members, their spot fell 0.4 m from the
        circle's centre, and the robot drove into the circle for 9 s while the whole circle's
        spot waited to be seen (seed 3124).
        """
        assert self.spot is not None
        held = float(np.hypot(*(self.spot - center[:2])))
        return held < ring - SPOT_INSIDE_MARGIN

    def _look_at_spots(
        self, spots: np.ndarray, frame: Any, pose: tuple[float, float, float]
    ) -> np.ndarray:
        """Record which candidate spots the camera sees free or taken; return the candidates
        that are not taken, those seen free first.

        A gap seen only from one side may hold members the camera could not see; once the
        camera looks at the spot, its depth says whether someone stands there.
        """
        for here in spots[:, :2].copy():
            seen = self._depth_at(here, pose, frame)
            if seen is None:
                continue
            depth, distance = seen
            if depth <= 0.05 or depth > distance + SPOT_PROBE_MARGIN:
                if not any(math.hypot(*(p - here)) < SPOT_FREE_CELL for p in self.seen_free):
                    self.seen_free.append(here)
            elif abs(depth - distance) <= SPOT_PROBE_MARGIN:
                self.seen_taken.append((here, self.time_s))
        self.seen_taken = [(p, t) for p, t in self.seen_taken if self.time_s - t < TAKEN_MEMORY_S]

        open_spots = [row for row in spots if not self._seen_taken(row[:2])]
        if not open_spots:
            return spots
        free = [row for row in open_spots if self._seen_free(row[:2])]
        return np.array(free or open_spots)

    def _seen_free(self, xy: np.ndarray) -> bool:
        return any(math.hypot(*(p - xy)) < SPOT_JUMP for p in self.seen_free)

    def _seen_taken(self, xy: np.ndarray) -> bool:
        return any(math.hypot(*(p - xy)) < SPOT_JUMP for p, _ in self.seen_taken)

    def _vector(
        self,
        group: dict[str, Any] | None,
        pose: tuple[float, float, float],
        speed: tuple[float, float],
        frame: Any = None,
    ) -> np.ndarray:
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)

        def local(px: float, py: float) -> tuple[float, float]:
            dx, dy = px - x, py - y
            return dx * c + dy * s, -dx * s + dy * c

        estimate = None
        members: set[int] = set()
        if group is not None:
            center = group["center"]
            # Only gaps about as wide as the widest are candidates: estimated positions make a
            # circle's other gaps look nearly as wide, and the spot sticks to the candidate
            # chosen before.
            spots = joining_spots(
                group["xy"],
                center,
                robot_radius=float(cast("JoinEnv", self.env.unwrapped).config["robot"]["radius"]),
                tolerance=CANDIDATE_GAP_TOLERANCE,
            )
            spots = self._clear_of_everyone(spots, center)
            if frame is not None:
                spots = self._look_at_spots(spots, frame, pose)
            radius = ring_radius(group["xy"], center)
            spot = self._smoothed_spot(spots, center, (x, y), radius)
            formation = recognise(group["xy"], group["yaw"], center)
            widest = math.atan2(spots[0, 1] - center[1], spots[0, 0] - center[0])
            kind = formation if formation != "other" else "circle"
            angle = viewing_angle(kind, center, widest, (x, y))
            estimate = O.GroupEstimate(
                spot=local(spot[0], spot[1]),
                spot_heading=math.remainder(float(spot[2]) - yaw, 2 * math.pi),
                center=local(center[0], center[1]),
                radius=radius,
                formation=formation,
                view_bin=viewing_bin(kind, angle),
                view_angle=angle,
                confidence=group["confidence"],
            )
            members = set(group["members"])
        self.last_group = estimate
        people = []
        for k, t in enumerate(self.tracks):
            lx, ly = local(*t.xy)
            people.append((lx * lx + ly * ly, lx, ly, t.yaw - yaw, float(k in members)))
        people.sort()
        points = []
        for ox, oy, _ in self.obstacles.values():
            lx, ly = local(ox, oy)
            points.append((lx * lx + ly * ly, lx, ly))
        points.sort()
        return O.encode(
            estimate, speed, [p[1:] for p in people], [p[1:] for p in points], self.max_range
        )
