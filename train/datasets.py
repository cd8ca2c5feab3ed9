"""Perception datasets generated from the simulator, mirroring the paper's two datasets.

Every frame is a :class:`~fjoin_env.scene.Scene` built here, rendered by the ego camera
(:class:`fjoin_env.camera.EgoCamera`) and read by the simulated pose estimator
(:class:`perception.detector.KeypointDetector`); labels come from the scene's ground truth.

Kinds of dataset (:data:`KINDS`)
--------------------------------
``formation``  the paper's own dataset: the four paper formations x the seven viewing angles
               (cells taken in turn, so balanced) x distances 2-5 m from the o-space centre;
               ``N_SUBJECTS`` "subjects" (body and clothing variants, fixed by the seed) of
               which each frame's members are drawn; lighting from the camera's exposure
               variation; cluttered backgrounds (tables and plants behind the group, room
               walls); partial occlusion (with probability ``occluder_probability`` a table or
               plant between the camera and a member: a table, lower than the camera,
               hides the legs; a plant has its edge 0.03-0.15 m beside the member's centre
               line as the camera sees it, and crosses nobody's line of sight, so it hides
               one side of the body and never a whole person). Default 14,112 frames (504 per
               cell; three times the paper's 4,692, the issue's minimum: the classifiers keep
               gaining from more). Split 80/20 stratified by (formation, angle bin), seed fixed.
``group``      the paper's EGO-GROUP subset: a paper formation seen from anywhere on the circle
               at 2-5 m plus 1-3 outliers in view: people alone, people near the group facing
               away, walkers, and the paper's hard case, an outlier close to the group (0.5-1 m
               outside its ring) with a member's orientation (+-20 deg). Default 6,000 frames
               (the paper: 969, 3.6 people per frame). Split 80/20 stratified by formation.
``formation_shifted``, ``group_shifted``
               the same generators with what the models never saw: distances 1.5-6 m, subjects
               of unseen body sizes (heights 1.50-1.56 or 1.89-1.95 m, builds 0.85-0.89 or
               1.12-1.20, against 1.58-1.87 m and 0.90-1.10 in training), twice the detector's
               keypoint position and score noise, occluders in front twice as often and full
               occlusion (a plant right in the line of sight hides a whole person). Never used
               for training or tuning.
``pose``       people for the body-yaw network alone (:class:`perception.features.
               OrientationRegressor`), which is limited by how many poses it sees: frames
               drawn as the group set draws them (a formation seen from anywhere at 2-5 m, 1-3
               outliers, the training subjects, occluders and noise), from a seed stream of
               their own, all in the training split. Default 20,000 frames, 3.5 people
               each; no classifier is fitted or scored on them. (With a 256-128 network,
               40,000 gave a better yaw than 20,000, 3.48 against 3.58 deg median on the
               held-out formation poses, but lower cross-validated formation and joint
               scores on the training split, 0.9830 and 0.9523 against 0.9847 and 0.9542.)

The viewing angle is set by inverting :func:`fjoin_env.formations.viewing_angle`: the camera
stands at ``centre + distance * unit(join_yaw + radians(angle + 90))`` (or the mirrored half,
drawn at random), faces the o-space centre with N(0, 3 deg) heading noise, and the label is the
ground-truth :func:`~fjoin_env.formations.viewing_bin` of where it actually stands
(face-to-face folds by a half turn, so its bins are -90..60 and it has 6 cells, 27 in all).

File format (schema ``fjoin-perception-dataset``, version :data:`SCHEMA_VERSION`)
------------------------------------------------------------------------------------
One compressed ``.npz`` per dataset (``numpy.load(path)``, no pickle), arrays:

======================  ===========  ======================================================
name                    shape/dtype  meaning
======================  ===========  ======================================================
``meta_json``           () str       JSON: schema, schema_version, kind, seed, n_frames,
                                     generator settings, formations (index order), fields
``keypoints``           (P,17,3) f4  every detected pose of every frame: x [px], y [px], score
``frame_start``         (F+1,) i8    poses of frame f are ``keypoints[frame_start[f]:
                                     frame_start[f+1]]``, left to right
``track_id``            (P,) i4      scene person index (-1: a detector ghost pose)
``in_group``            (P,) u1      1 if the pose is a member of the frame's group, else 0
``ground_xy``           (P,2) f4     true ground position [m], robot frame (x ahead, y left)
``body_yaw``            (P,) f4      true body yaw [rad] in the robot frame (NaN: ghost)
``head_yaw``            (P,) f4      true head yaw [rad] in the robot frame (NaN: ghost)
``formation``           (F,) i1      index into ``meta["formations"]``
``angle_deg``           (F,) f4      true viewing angle [deg] (folded, -90..90)
``angle_bin``           (F,) i2      its bin: -90, -60, ..., 90 (face-to-face: -90..60)
``distance_m``          (F,) f4      camera to o-space centre [m]
``n_members``           (F,) i1      members in the scene (2 or 3)
``n_outliers``          (F,) i1      outliers in the scene
``hard_outlier``        (F,) u1      1 if the frame has an outlier of the hard kind
``occluder``            (F,) u1      1 if an occluder was placed in front of the group
``split``               (F,) u1      0 train, 1 test (shifted sets: all 1; pose set: all 0)
``image_size``          (2,) i4      width, height [px]
======================  ===========  ======================================================

Generation is parallel over processes; frame ``i`` of a dataset draws only from
``numpy.random.default_rng([seed, kind_code, i])``, so results do not depend on the number of
workers. Regenerate everything with ``python -m train.datasets --out DIR`` (``fjoin train
perception`` does it on demand).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from fjoin_env import formations as F
from fjoin_env.body import Appearance, sample_appearance
from fjoin_env.geometry import world_to_robot, wrap_angle, wrap_angles
from fjoin_env.scene import Obstacle, PlacementError, Scene

SCHEMA = "fjoin-perception-dataset"
SCHEMA_VERSION = 1
KINDS: tuple[str, ...] = ("formation", "group", "formation_shifted", "group_shifted", "pose")
_KIND_CODE = {kind: code for code, kind in enumerate(KINDS)}
DEFAULT_FRAMES: dict[str, int] = {
    "formation": 14112,
    "group": 6000,
    "formation_shifted": 3360,
    "group_shifted": 1200,
    "pose": 20000,
}
MIN_FRAMES: dict[str, int] = {
    "formation": 56,
    "group": 20,
    "formation_shifted": 28,
    "group_shifted": 10,
    "pose": 20,
}
FORMATIONS = F.PAPER_FORMATIONS
CELLS: tuple[tuple[str, int], ...] = tuple((k, b) for k in FORMATIONS for b in F.VIEW_BINS_DEG)
N_SUBJECTS = 8
TEST_FRACTION = 0.2
ROOM = (16.0, 16.0)  # [m] big enough for a camera 6 m from a centred group
HEADING_NOISE = math.radians(3.0)  # [rad] std of the camera's heading around the o-space centre
ANGLE_JITTER = 5.0  # [deg] std of the viewing angle around the cell's nominal angle
MAX_HEAD_OFFSET = math.radians(45.0)  # [rad] people look at the speaker, up to this
MAX_TRIES = 200  # rejection sampling budget per object
# [m] where a plant that hides part of a member (training sets) has its edge, seen at the member's
# distance: this far beside their centre line, so one side of the body (about 0.2 m wide) is hidden.
PLANT_EDGE_BESIDE_CENTRE = (0.03, 0.15)


@dataclass(frozen=True)
class Settings:
    """What differs between the training and the shifted datasets."""

    distance: tuple[float, float]  # [m] camera to o-space centre
    heights: tuple[
        tuple[float, float], ...
    ]  # [m] subjects' height ranges (one per subject, cycled)
    builds: tuple[tuple[float, float], ...]  # subjects' build ranges (cycled)
    noise_gain: float  # detector position and score noise, x the detector's defaults
    occluder_probability: float  # a table or plant between the camera and the group
    subject_seed: int  # which subjects
    full_occlusion: bool  # occluders may hide a whole person (else only a part)


TRAIN_SETTINGS = Settings(
    distance=(2.0, 5.0),
    heights=((1.58, 1.87),),
    builds=((0.90, 1.10),),
    noise_gain=1.0,
    occluder_probability=0.3,
    subject_seed=1,
    full_occlusion=False,
)
SHIFTED_SETTINGS = Settings(
    distance=(1.5, 6.0),
    heights=((1.50, 1.56), (1.89, 1.95)),
    builds=((0.85, 0.89), (1.12, 1.20)),
    noise_gain=2.0,
    occluder_probability=0.6,
    subject_seed=2,
    full_occlusion=True,
)


def settings_for(kind: str) -> Settings:
    check_kind(kind)
    return SHIFTED_SETTINGS if kind.endswith("_shifted") else TRAIN_SETTINGS


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"unknown dataset kind {kind!r}; known: {', '.join(KINDS)}")
    return kind


def subjects(settings: Settings) -> list[Appearance]:
    """The ``N_SUBJECTS`` subjects (body and clothing) of a setting, fixed by its seed."""
    rng = np.random.default_rng([20240, settings.subject_seed])
    out = []
    for i in range(N_SUBJECTS):
        heights = settings.heights[i % len(settings.heights)]
        builds = settings.builds[(i // len(settings.heights)) % len(settings.builds)]
        out.append(sample_appearance(rng, heights, builds))
    return out


# --------------------------------------------------------------------------------- one frame
@dataclass
class Frame:
    """One generated frame: detections and labels."""

    keypoints: np.ndarray  # (n, 17, 3)
    track_id: np.ndarray  # (n,)
    in_group: np.ndarray  # (n,) bool
    ground_xy: np.ndarray  # (n, 2) [m] true ground position in the robot frame (x fwd, y left)
    body_yaw: np.ndarray  # (n,) [rad] true body yaw in the robot frame
    head_yaw: np.ndarray  # (n,) [rad] true head yaw in the robot frame
    formation: str
    angle_deg: float
    angle_bin: int
    distance_m: float
    n_members: int
    n_outliers: int
    hard_outlier: bool
    occluder: bool
    image_size: tuple[int, int]


class _Builder:
    """Builds one frame's scene from a generator (people, clutter, camera pose)."""

    def __init__(self, kind: str, index: int, seed: int, pool: list[Appearance]) -> None:
        self.kind = kind
        self.settings = settings_for(kind)
        self.rng = np.random.default_rng([seed, _KIND_CODE[kind], index])
        self.index = index
        self.pool = pool
        self.positions: list[np.ndarray] = []
        self.yaws: list[float] = []
        self.roles: list[str] = []
        self.group_of: list[int] = []
        self.obstacles: list[Obstacle] = []

    # -- the group and the camera --------------------------------------------------------------
    def build(self) -> tuple[Scene, np.ndarray, dict[str, Any]]:
        rng = self.rng
        nominal: float  # [deg] the viewing angle aimed at
        if self.kind.startswith("formation"):
            formation, nominal = CELLS[self.index % len(CELLS)]
            nominal = nominal + float(rng.normal(0.0, ANGLE_JITTER))
        else:
            formation = FORMATIONS[self.index % len(FORMATIONS)]
            nominal = float(rng.uniform(-90.0, 90.0))
        centre = np.array(ROOM) / 2.0 + rng.uniform(-0.5, 0.5, 2)
        join_yaw = float(rng.uniform(-math.pi, math.pi))
        pos, yaw = F.generate(formation, centre, join_yaw, rng)
        for p, a in zip(pos, yaw, strict=True):
            self._add(p, float(a), "member", 0)
        truth = F.make_truth(formation, np.arange(len(pos)), pos, centre, join_yaw)
        distance = float(rng.uniform(*self.settings.distance))
        mirrored = bool(rng.random() < 0.5)
        bearing = join_yaw + math.radians(nominal + 90.0) * (-1.0 if mirrored else 1.0)
        camera_xy = centre + distance * np.array([math.cos(bearing), math.sin(bearing)])
        heading = wrap_angle(bearing + math.pi + float(rng.normal(0.0, HEADING_NOISE)))
        robot_pose = np.array([camera_xy[0], camera_xy[1], heading])
        angle = F.viewing_angle(formation, centre, join_yaw, camera_xy)
        info: dict[str, Any] = {
            "formation": formation,
            "angle_deg": angle,
            "angle_bin": F.viewing_bin(formation, angle),
            "distance_m": distance,
            "n_members": len(pos),
            "hard_outlier": False,
            "occluder": False,
        }
        if self.kind.startswith("group") or self.kind == "pose":
            n_out = int(rng.choice([1, 2, 3], p=[0.5, 0.35, 0.15]))
            for _ in range(n_out):
                outlier_kind = str(
                    rng.choice(["alone", "near_away", "hard", "walker"], p=[0.3, 0.25, 0.25, 0.2])
                )
                self._place_outlier(outlier_kind, truth, robot_pose)
                info["hard_outlier"] |= outlier_kind == "hard"
        info["n_outliers"] = len(self.positions) - len(pos)
        if rng.random() < self.settings.occluder_probability:
            info["occluder"] = self._place_occluder(robot_pose)
        self._place_background(centre, robot_pose)
        scene = self._scene(truth, robot_pose)
        return scene, robot_pose, info

    def _add(self, xy: np.ndarray, yaw: float, role: str, group: int) -> None:
        self.positions.append(np.asarray(xy, dtype=float))
        self.yaws.append(wrap_angle(yaw))
        self.roles.append(role)
        self.group_of.append(group)

    def _clear(self, xy: np.ndarray, clearance: float) -> bool:
        return all(np.hypot(*(xy - p)) >= clearance for p in self.positions)

    def _in_view(self, xy: np.ndarray, robot_pose: np.ndarray, half_fov: float) -> bool:
        d = xy - robot_pose[:2]
        rng_m = float(np.hypot(*d))
        bearing = wrap_angle(math.atan2(d[1], d[0]) - robot_pose[2])
        return rng_m >= 1.3 and abs(bearing) <= half_fov

    # -- outliers ------------------------------------------------------------------------------
    def _place_outlier(self, kind: str, truth: F.GroupTruth, robot_pose: np.ndarray) -> None:
        rng = self.rng
        half_fov = math.radians(28.0)  # inside the camera's ~69 deg field of view
        for _ in range(MAX_TRIES):
            if kind in ("near_away", "hard"):
                ang = float(rng.uniform(-math.pi, math.pi))
                gap = rng.uniform(0.6, 1.2) if kind == "near_away" else rng.uniform(0.5, 1.0)
                xy = truth.center + (truth.radius + gap) * np.array([math.cos(ang), math.sin(ang)])
                if kind == "near_away":
                    away = float(rng.uniform(math.radians(60), math.pi)) * float(
                        rng.choice([-1, 1])
                    )
                    yaw = ang + math.pi + away
                else:
                    members = truth.members
                    nearest = members[
                        np.argmin([np.hypot(*(xy - self.positions[m])) for m in members])
                    ]
                    yaw = self.yaws[int(nearest)] + float(rng.normal(0.0, math.radians(10.0)))
            else:
                dist = float(rng.uniform(1.5, 8.0))
                bearing = robot_pose[2] + float(rng.uniform(-half_fov, half_fov))
                xy = robot_pose[:2] + dist * np.array([math.cos(bearing), math.sin(bearing)])
                if np.hypot(*(xy - truth.center)) < truth.radius + 1.0:
                    continue
                yaw = float(rng.uniform(-math.pi, math.pi))
            if not (0.5 <= xy[0] <= ROOM[0] - 0.5 and 0.5 <= xy[1] <= ROOM[1] - 0.5):
                continue
            if not self._in_view(xy, robot_pose, half_fov) or not self._clear(xy, 0.6):
                continue
            self._add(xy, yaw, "walker" if kind == "walker" else "outlier", -1)
            return
        raise PlacementError(f"could not place a {kind} outlier after {MAX_TRIES} tries")

    # -- clutter -------------------------------------------------------------------------------
    def _obstacle(self, xy: np.ndarray, table: bool) -> Obstacle:
        rng = self.rng
        if table:
            size = (float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.5, 0.8)))
            height = float(rng.uniform(0.72, 1.1))
        else:
            r = float(rng.uniform(0.18, 0.3))
            size, height = (r, r), float(rng.uniform(0.9, 1.7))
        kind = "table" if table else "plant"
        return Obstacle(
            kind, (float(xy[0]), float(xy[1])), size, float(rng.uniform(-math.pi, math.pi)), height
        )

    def _place_occluder(self, robot_pose: np.ndarray) -> bool:
        # Between the camera and one member. Partial (training): a table hiding the legs, or a
        # plant beside the line of sight hiding one side of the body. Full (shifted set): a
        # plant may stand right in the line of sight and hide the whole person.
        rng = self.rng
        members = [i for i, g in enumerate(self.group_of) if g == 0]
        for _ in range(MAX_TRIES):
            target = self.positions[members[int(rng.integers(len(members)))]]
            t = float(rng.uniform(0.35, 0.7))
            ray = target - robot_pose[:2]
            across = np.array([-ray[1], ray[0]]) / max(float(np.hypot(*ray)), 1e-6)
            table = bool(rng.random() < 0.6)
            o = self._obstacle(robot_pose[:2] + t * ray, table=table)
            partial_plant = not (table or self.settings.full_occlusion)
            if partial_plant:
                # The plant's edge, seen at the target's distance, falls beside the target's
                # centre line: it hides that side of the body and leaves the other in view.
                edge = float(rng.uniform(*PLANT_EDGE_BESIDE_CENTRE))
                offset = (o.radius + t * edge) * float(rng.choice([-1.0, 1.0]))
            else:
                offset = float(rng.normal(0.0, 0.15))
            xy = robot_pose[:2] + t * ray + offset * across
            o = dataclasses.replace(o, center=(float(xy[0]), float(xy[1])))
            if np.hypot(*(xy - robot_pose[:2])) < o.radius + 0.6:
                continue
            if not self._clear(xy, o.radius + 0.3):
                continue
            if partial_plant and self._crosses_a_line_of_sight(o, robot_pose, members):
                continue
            self.obstacles.append(o)
            return True
        return False  # a crowded view: no room for an occluder (recorded in the labels)

    def _crosses_a_line_of_sight(
        self, plant: Obstacle, robot_pose: np.ndarray, members: list[int]
    ) -> bool:
        # A plant across the line from the camera to a member's centre hides all of them when
        # it is taller than the camera, which only the shifted set allows.
        camera = robot_pose[:2]
        centre = np.asarray(plant.center)
        for m in members:
            ray = self.positions[m] - camera
            along = float(np.clip(np.dot(centre - camera, ray) / np.dot(ray, ray), 0.0, 1.0))
            if np.hypot(*(camera + along * ray - centre)) < plant.radius:
                return True
        return False

    def _place_background(self, centre: np.ndarray, robot_pose: np.ndarray) -> None:
        # Tables and plants behind the group, seen around and between the people.
        rng = self.rng
        away = math.atan2(*(centre - robot_pose[:2])[::-1])
        for _ in range(int(rng.integers(1, 5))):
            for _ in range(MAX_TRIES // 10):
                ang = away + float(rng.uniform(-1.0, 1.0))
                xy = centre + float(rng.uniform(1.8, 4.5)) * np.array(
                    [math.cos(ang), math.sin(ang)]
                )
                o = self._obstacle(xy, table=bool(rng.random() < 0.5))
                if not (1.0 <= xy[0] <= ROOM[0] - 1.0 and 1.0 <= xy[1] <= ROOM[1] - 1.0):
                    continue
                if not self._clear(xy, o.radius + 0.4):
                    continue
                if any(
                    np.hypot(*(xy - np.array(b.center))) < o.radius + b.radius + 0.2
                    for b in self.obstacles
                ):
                    continue
                self.obstacles.append(o)
                break

    # -- the scene -----------------------------------------------------------------------------
    def _scene(self, truth: F.GroupTruth, robot_pose: np.ndarray) -> Scene:
        rng = self.rng
        n = len(self.positions)
        positions = np.array(self.positions).reshape(n, 2)
        body_yaw = np.array(self.yaws)
        head = self._head_offsets(positions, body_yaw)
        chosen = rng.choice(len(self.pool), size=n, replace=False)
        looks = [
            dataclasses.replace(
                self.pool[int(c)],
                arm_pose=str(
                    rng.choice(["hanging", "gesturing", "holding_cup", "hands_in_pockets"])
                ),
                sway_phase=float(rng.uniform(0.0, 2.0 * math.pi)),
            )
            for c in chosen
        ]
        w, h = ROOM
        t = 0.1
        walls = [
            Obstacle("wall", (w / 2, -t / 2), (w + 2 * t, t), 0.0, 2.5),
            Obstacle("wall", (w / 2, h + t / 2), (w + 2 * t, t), 0.0, 2.5),
            Obstacle("wall", (-t / 2, h / 2), (h + 2 * t, t), math.pi / 2, 2.5),
            Obstacle("wall", (w + t / 2, h / 2), (h + 2 * t, t), math.pi / 2, 2.5),
        ]
        return Scene(
            positions=positions,
            body_yaw=body_yaw,
            head_offset=head,
            velocities=np.zeros((n, 2)),
            roles=list(self.roles),
            group_of=np.array(self.group_of, dtype=int),
            appearances=looks,
            groups=[truth],
            obstacles=self.obstacles + walls,
            room_size=ROOM,
            robot_start=robot_pose.copy(),
            target_group=0,
        )

    def _head_offsets(self, positions: np.ndarray, body_yaw: np.ndarray) -> np.ndarray:
        # Members look at whoever speaks (the speaker at a listener), outliers glance about.
        rng = self.rng
        head = np.zeros(len(positions))
        members = [i for i, g in enumerate(self.group_of) if g == 0]
        speaker = members[int(rng.integers(len(members)))]
        for i in range(len(positions)):
            if i in members:
                others = [m for m in members if m != i]
                focus = speaker if i != speaker else others[int(rng.integers(len(others)))]
                d = positions[focus] - positions[i]
                want = wrap_angle(math.atan2(d[1], d[0]) - body_yaw[i])
                head[i] = float(np.clip(want, -MAX_HEAD_OFFSET, MAX_HEAD_OFFSET))
                head[i] += float(rng.normal(0.0, math.radians(5.0)))
            else:
                head[i] = float(
                    np.clip(rng.normal(0.0, math.radians(15.0)), -MAX_HEAD_OFFSET, MAX_HEAD_OFFSET)
                )
        return head


# ------------------------------------------------------------------------------ the workers
_WORKER: dict[str, Any] = {}


def _init_worker(settings_by_kind: dict[str, Settings]) -> None:
    from fjoin_env.camera import EgoCamera
    from fjoin_env.config import default_config
    from perception.detector import KeypointDetector

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER["camera"] = EgoCamera(default_config()["camera"])
    base = KeypointDetector()
    _WORKER["detectors"] = {}
    _WORKER["pools"] = {}
    for kind, settings in settings_by_kind.items():
        gain = settings.noise_gain
        _WORKER["detectors"][kind] = (
            base
            if gain == 1.0
            else KeypointDetector(
                score_noise=base.score_noise * gain,
                position_noise_px=base.position_noise_px * gain,
                position_noise_rel=base.position_noise_rel * gain,
            )
        )
        _WORKER["pools"][kind] = subjects(settings)


def _make_frame(job: tuple[str, int, int]) -> Frame:
    kind, index, seed = job
    builder = _Builder(kind, index, seed, _WORKER["pools"][kind])
    scene, robot_pose, info = builder.build()
    rng = builder.rng
    camera = _WORKER["camera"]
    lighting = camera.sample_lighting(rng)  # each frame its own light (the paper varied it)
    frame = camera.render(scene, robot_pose, float(rng.uniform(0.0, 60.0)), rng, lighting=lighting)
    det = _WORKER["detectors"][kind].detect(frame, rng)
    kp = det.array().astype(np.float32)
    track = np.array([p.track_id for p in det.poses], dtype=np.int32)
    members = set(int(m) for m in scene.groups[0].members)
    in_group = np.array([int(t) in members for t in track], dtype=bool)
    size = (int(det.image_size[0]), int(det.image_size[1]))
    # Ground truth of each detected person in the robot frame (NaN for ghost poses).
    real = track >= 0
    ground = np.full((len(track), 2), np.nan)
    body = np.full(len(track), np.nan)
    head = np.full(len(track), np.nan)
    if real.any():
        ids = track[real]
        ground[real] = world_to_robot(scene.positions[ids], robot_pose[:2], float(robot_pose[2]))
        body[real] = wrap_angles(scene.body_yaw[ids] - robot_pose[2])
        head[real] = wrap_angles(scene.head_yaw[ids] - robot_pose[2])
    return Frame(
        keypoints=kp,
        track_id=track,
        in_group=in_group,
        ground_xy=ground,
        body_yaw=body,
        head_yaw=head,
        image_size=size,
        **info,
    )


def generate(
    kind: str,
    n_frames: int,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """Generate a dataset as the arrays of the file format (see the module docstring)."""
    check_kind(kind)
    if n_frames < MIN_FRAMES[kind]:
        raise ValueError(
            f"a {kind} dataset needs at least {MIN_FRAMES[kind]} frames, got {n_frames}"
        )
    workers = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    jobs = [(kind, i, int(seed)) for i in range(n_frames)]
    settings = {kind: settings_for(kind)}
    frames: list[Frame] = []
    from tqdm import tqdm

    bar = tqdm(
        total=n_frames, desc=f"{kind} frames", file=sys.stderr, disable=not progress, unit="fr"
    )
    if workers == 1:
        _init_worker(settings)
        for job in jobs:
            frames.append(_make_frame(job))
            bar.update()
    else:
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(settings,)) as pool:
            for frame in pool.imap(_make_frame, jobs, chunksize=16):
                frames.append(frame)
                bar.update()
    bar.close()
    return _to_arrays(kind, frames, seed)


def _to_arrays(kind: str, frames: list[Frame], seed: int) -> dict[str, np.ndarray]:
    counts = np.array([len(f.keypoints) for f in frames], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(counts)])
    kp = [f.keypoints for f in frames if len(f.keypoints)]
    formation = np.array([FORMATIONS.index(f.formation) for f in frames], dtype=np.int8)
    bins = np.array([f.angle_bin for f in frames], dtype=np.int16)
    split = split_labels(kind, formation, bins, seed)
    settings = settings_for(kind)
    meta = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "kind": kind,
        "seed": int(seed),
        "n_frames": len(frames),
        "formations": list(FORMATIONS),
        "settings": dataclasses.asdict(settings),
        "n_subjects": N_SUBJECTS,
        "test_fraction": TEST_FRACTION,
        "generator_fingerprint": generator_fingerprint(),
        "fields": _FIELDS,
    }
    return {
        "meta_json": np.array(json.dumps(meta, sort_keys=True)),
        "keypoints": np.concatenate(kp).astype(np.float32)
        if kp
        else np.zeros((0, 17, 3), np.float32),
        "frame_start": start,
        "track_id": np.concatenate([f.track_id for f in frames]).astype(np.int32),
        "in_group": np.concatenate([f.in_group for f in frames]).astype(np.uint8),
        "ground_xy": np.concatenate([f.ground_xy for f in frames]).astype(np.float32),
        "body_yaw": np.concatenate([f.body_yaw for f in frames]).astype(np.float32),
        "head_yaw": np.concatenate([f.head_yaw for f in frames]).astype(np.float32),
        "formation": formation,
        "angle_deg": np.array([f.angle_deg for f in frames], dtype=np.float32),
        "angle_bin": bins,
        "distance_m": np.array([f.distance_m for f in frames], dtype=np.float32),
        "n_members": np.array([f.n_members for f in frames], dtype=np.int8),
        "n_outliers": np.array([f.n_outliers for f in frames], dtype=np.int8),
        "hard_outlier": np.array([f.hard_outlier for f in frames], dtype=np.uint8),
        "occluder": np.array([f.occluder for f in frames], dtype=np.uint8),
        "split": split,
        "image_size": np.array(frames[0].image_size if frames else (640, 480), dtype=np.int32),
    }


_FIELDS: dict[str, str] = {
    "keypoints": "(P,17,3) float32: every detected pose, x [px], y [px], score",
    "frame_start": "(F+1,) int64: frame f holds poses frame_start[f]:frame_start[f+1], L to R",
    "track_id": "(P,) int32: scene person index, -1 for a detector ghost",
    "in_group": "(P,) uint8: 1 member of the frame's group, 0 outlier or ghost",
    "ground_xy": "(P,2) float32: true ground position [m], robot frame (x fwd, y left); NaN ghost",
    "body_yaw": "(P,) float32: true body yaw [rad] in the robot frame; NaN for a ghost",
    "head_yaw": "(P,) float32: true head yaw [rad] in the robot frame; NaN for a ghost",
    "formation": "(F,) int8: index into formations",
    "angle_deg": "(F,) float32: true viewing angle [deg], folded to -90..90",
    "angle_bin": "(F,) int16: viewing bin, -90..90 step 30 (face-to-face -90..60)",
    "distance_m": "(F,) float32: camera to o-space centre [m]",
    "n_members": "(F,) int8: members in the scene",
    "n_outliers": "(F,) int8: outliers in the scene",
    "hard_outlier": "(F,) uint8: an outlier close to the group with a member's orientation",
    "occluder": "(F,) uint8: an occluder stands between the camera and the group",
    "split": "(F,) uint8: 0 train, 1 test (shifted sets: all 1; pose set: all 0)",
    "image_size": "(2,) int32: width, height [px]",
}


def split_labels(kind: str, formation: np.ndarray, bins: np.ndarray, seed: int) -> np.ndarray:
    """0 train / 1 test: 80/20 stratified by (formation, angle bin) or by formation, seeded."""
    from sklearn.model_selection import train_test_split

    n = len(formation)
    if kind.endswith("_shifted"):
        return np.ones(n, dtype=np.uint8)
    if kind == "pose":
        return np.zeros(n, dtype=np.uint8)
    strata = formation.astype(np.int64) * 1000 + (
        bins.astype(np.int64) + 90 if kind == "formation" else 0
    )
    _, counts = np.unique(strata, return_counts=True)
    # Tiny sets cannot stratify: every stratum needs two frames and the test set one of each.
    can = counts.min() >= 2 and int(np.ceil(TEST_FRACTION * n)) >= len(counts)
    stratify = strata if can else None
    _, test = train_test_split(
        np.arange(n), test_size=TEST_FRACTION, random_state=seed, stratify=stratify
    )
    split = np.zeros(n, dtype=np.uint8)
    split[test] = 1
    return split


# ------------------------------------------------------------------------------ files
def save(arrays: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write a dataset's arrays as a compressed ``.npz``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    # Any values: mypy would match an array in **arrays against savez's allow_pickle flag.
    np.savez_compressed(tmp, **cast(dict[str, Any], arrays))
    tmp.replace(path)
    return path


@dataclass
class Dataset:
    """A loaded dataset file: its arrays and accessors for the models' inputs."""

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def n_frames(self) -> int:
        return len(self.arrays["formation"])

    @property
    def image_size(self) -> tuple[int, int]:
        w, h = self.arrays["image_size"].tolist()
        return int(w), int(h)

    def frame_keypoints(self, f: int) -> np.ndarray:
        s = self.arrays["frame_start"]
        return self.arrays["keypoints"][s[f] : s[f + 1]].astype(np.float64)

    def indices(self, split: str | None = None) -> np.ndarray:
        """Frame indices of ``"train"``, ``"test"`` or all (``None``)."""
        if split is None:
            return np.arange(self.n_frames)
        code = {"train": 0, "test": 1}[split]
        return np.flatnonzero(self.arrays["split"] == code)

    def formations(self, idx: np.ndarray) -> np.ndarray:
        return np.array(
            [self.meta["formations"][int(i)] for i in self.arrays["formation"][idx]], dtype=object
        )

    def angle_bins(self, idx: np.ndarray) -> np.ndarray:
        return self.arrays["angle_bin"][idx].astype(int)

    def member_groups(self, idx: np.ndarray) -> list[np.ndarray]:
        """Each frame's group members' poses, ``(n, 17, 3)`` left to right (ghosts dropped)."""
        s, member = self.arrays["frame_start"], self.arrays["in_group"].astype(bool)
        kp = self.arrays["keypoints"]
        return [kp[s[f] : s[f + 1]][member[s[f] : s[f + 1]]].astype(np.float64) for f in idx]

    def sequences(self, idx: np.ndarray) -> tuple[list[np.ndarray], list[list[str]]]:
        """Every frame's poses left to right and their G/O labels, for the CRF."""
        s, member = self.arrays["frame_start"], self.arrays["in_group"].astype(bool)
        kp = self.arrays["keypoints"]
        X = [kp[s[f] : s[f + 1]].astype(np.float64) for f in idx]
        y = [["G" if m else "O" for m in member[s[f] : s[f + 1]]] for f in idx]
        return X, y

    def pose_truth(self, idx: np.ndarray, members_only: bool = True) -> dict[str, np.ndarray]:
        """Per-pose ground truth of frames ``idx`` (concatenated): keypoints, ground, yaws."""
        s, member = self.arrays["frame_start"], self.arrays["in_group"].astype(bool)
        rows = (
            np.concatenate([np.arange(s[f], s[f + 1]) for f in idx])
            if len(idx)
            else np.zeros(0, int)
        )
        rows = rows[self.arrays["track_id"][rows] >= 0]
        if members_only:
            rows = rows[member[rows]]
        return {
            "keypoints": self.arrays["keypoints"][rows].astype(np.float64),
            "ground_xy": self.arrays["ground_xy"][rows].astype(np.float64),
            "body_yaw": self.arrays["body_yaw"][rows].astype(np.float64),
            "head_yaw": self.arrays["head_yaw"][rows].astype(np.float64),
        }

    def summary(self) -> dict[str, Any]:
        """Counts a report shows: frames, poses, people per frame, members seen, hard cases."""
        counts = np.diff(self.arrays["frame_start"])
        return {
            "kind": self.meta["kind"],
            "frames": self.n_frames,
            "train_frames": int((self.arrays["split"] == 0).sum()),
            "test_frames": int((self.arrays["split"] == 1).sum()),
            "poses": int(counts.sum()),
            "people_per_frame": float(counts.mean()) if len(counts) else 0.0,
            "frames_without_people": int((counts == 0).sum()),
            "ghost_poses": int((self.arrays["track_id"] < 0).sum()),
            "outlier_poses": int((self.arrays["in_group"] == 0).sum()),
            "frames_with_hard_outlier": int(self.arrays["hard_outlier"].sum()),
            "frames_with_occluder": int(self.arrays["occluder"].sum()),
        }


def load(path: str | Path) -> Dataset:
    """Read and check a dataset file; a wrong schema or a missing array is a clear error."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"dataset {path} does not exist; make it with `python -m train.datasets`"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable dataset file: {exc}") from None
    if "meta_json" not in arrays:
        raise ValueError(f"{path}: not a fjoin perception dataset (no meta_json)")
    meta = json.loads(str(arrays.pop("meta_json")))
    if meta.get("schema") != SCHEMA:
        raise ValueError(f"{path}: schema is {meta.get('schema')!r}, expected {SCHEMA!r}")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(
            f"{path}: schema version {meta.get('schema_version')} but this fjoin reads "
            f"{SCHEMA_VERSION}; regenerate with `python -m train.datasets`"
        )
    missing = sorted(set(_FIELDS) - set(arrays))
    if missing:
        raise ValueError(f"{path}: dataset is missing arrays {missing}")
    n = len(arrays["formation"])
    if len(arrays["frame_start"]) != n + 1 or arrays["frame_start"][-1] != len(arrays["keypoints"]):
        raise ValueError(f"{path}: frame_start does not match the frames and poses")
    return Dataset(meta, arrays)


# The code that decides what a frame holds: a change to any of it makes a new cache entry.
_GENERATOR_MODULES = (
    "train.datasets", "fjoin_env.camera", "fjoin_env.skeleton", "fjoin_env.body",
    "fjoin_env.formations", "fjoin_env.scene", "perception.detector",
)  # fmt: skip


def generator_fingerprint() -> str:
    """8 hex digits of a hash over the generator's source files (renderer, detector, here)."""
    import hashlib
    import importlib.util

    digest = hashlib.sha256()
    for name in _GENERATOR_MODULES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin and Path(spec.origin).exists():
            digest.update(Path(spec.origin).read_bytes())
    return digest.hexdigest()[:8]


def dataset_path(directory: str | Path, kind: str, n_frames: int, seed: int) -> Path:
    """Where a dataset of these settings is cached: the name carries what defines it, including
    :func:`generator_fingerprint`, so a changed renderer or detector never reads stale data."""
    name = f"{kind}_n{n_frames}_s{seed}_v{SCHEMA_VERSION}_{generator_fingerprint()}.npz"
    return Path(directory) / name


def load_or_generate(
    directory: str | Path,
    kind: str,
    n_frames: int,
    seed: int = 0,
    workers: int | None = None,
    regenerate: bool = False,
    progress: bool = True,
) -> Dataset:
    """The cached dataset if it exists (and ``regenerate`` is false), else generate and save it."""
    path = dataset_path(directory, kind, n_frames, seed)
    if regenerate or not path.exists():
        save(generate(kind, n_frames, seed, workers, progress), path)
    return load(path)


def frame_counts(n_formation: int | None = None) -> dict[str, int]:
    """Frames per kind; one number scales all four kinds from the defaults."""
    if n_formation is None:
        return dict(DEFAULT_FRAMES)
    scale = n_formation / DEFAULT_FRAMES["formation"]
    return {k: max(MIN_FRAMES[k], int(round(v * scale))) for k, v in DEFAULT_FRAMES.items()} | {
        "formation": max(MIN_FRAMES["formation"], int(n_formation))
    }


# ------------------------------------------------------------------------------ command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=default_data_dir(), help="dataset directory")
    parser.add_argument(
        "--n-frames", type=int, default=None, help="formation frames (others scale)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")


def default_data_dir() -> Path:
    """``$FJOIN_DATA`` or ``~/.cache/fjoin/perception``: generated data stays out of the tree."""
    env = os.environ.get("FJOIN_DATA")
    return Path(env) if env else Path.home() / ".cache" / "fjoin" / "perception"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m train.datasets", description="regenerate perception datasets"
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    for kind, n in frame_counts(args.n_frames).items():
        path = dataset_path(args.out, kind, n, args.seed)
        save(generate(kind, n, args.seed, args.workers), path)
        print(json.dumps(load(path).summary() | {"path": str(path)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
