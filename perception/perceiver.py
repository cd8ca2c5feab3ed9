"""The Perceiver: from one camera frame (or detected poses) to what a controller needs.

Pipeline, every step in the robot frame (x forward, y left, metres):

1. **Keypoints**: the frame's poses from the keypoint detector (or poses a real estimator
   gave, with the camera's intrinsics).
2. **People**: each pose's ground position and facing (:mod:`perception.ground`), from
   depth where there is depth, from the ground plane and the camera height otherwise.
3. **Groups**: every F-formation among them with the world-frame detector
   (:mod:`perception.groups`, ``grouping="world"``, the default), or the paper's CRF
   (``grouping="crf"``: one group, the people it labels G, needs a trained CRF).
4. **Group of interest** (``target``): ``"nearest"``, the group whose o-space centre is
   nearest the robot among those seen well (mean member confidence at least
   ``WELL_SEEN``; if none is, the nearest of all); or a point ``(x, y)`` in the robot frame,
   the group nearest it (a tracker keeps its group this way).
5. **Formation and viewing angle**: the paper's joint SVM (formation and angle bin in one
   class) on the members' keypoints when its model is loaded and the geometry says the group
   is one of the paper's four; otherwise the shape recognised from the estimated positions
   and orientations (:func:`fjoin_env.formations.recognise`, confidence: the members' mean
   confidence) and the viewing angle of the robot against the widest gap's direction.
6. **Joining spots**: :func:`fjoin_env.formations.joining_spots` on the members' estimated
   positions round the estimated o-space centre.

Zero people, one person, only outliers, poses with NaN keypoints: a :class:`SceneEstimate`
with no groups (``target is None``), never an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fjoin_env.formations import (
    PAPER_FORMATIONS,
    joining_spots,
    recognise,
    ring_radius,
    viewing_angle,
    viewing_bin,
)
from fjoin_env.frames import CameraIntrinsics, EgoFrame
from perception.classifiers import split_joint_label
from perception.features import Group
from perception.ground import CameraMount, GroundProjector, PersonEstimate
from perception.groups import GroupParams, detect
from perception.keypoints import Detections

GROUPINGS = ("world", "crf")
WELL_SEEN = 0.4  # mean member confidence of a group the robot can rely on
MODEL_NAMES = ("crf", "formation", "angle", "joint", "orientation")


@dataclass
class GroupSeen:
    """One group as perception sees it (robot frame)."""

    members: list[int]  # indices into SceneEstimate.people
    center: np.ndarray  # (2,) [m] o-space centre
    radius: float  # [m] members' mean distance to the centre
    spots: np.ndarray  # (k, 3) joining spots: x, y [m], heading [rad] facing the centre
    formation: str
    formation_confidence: float
    view_angle: float  # [deg] the paper's approach angle from where the robot is
    view_bin: int  # [deg]
    confidence: float  # mean member confidence
    methods: dict[str, str] = field(default_factory=dict)  # which method gave what


@dataclass
class SceneEstimate:
    """Everything perceived in one frame."""

    people: list[PersonEstimate]
    groups: list[GroupSeen]
    outliers: list[int]
    target: int | None  # index into groups
    detections: Detections

    @property
    def target_group(self) -> GroupSeen | None:
        return None if self.target is None else self.groups[self.target]


def load_models(directory: str | Path) -> dict[str, Any]:
    """The trained models found in ``directory`` (``crf``, ``formation``, ``angle``,
    ``joint``, ``orientation``), as ``fjoin train perception`` writes them."""
    from perception.model_io import SUFFIX, load_model

    found = {}
    for name in MODEL_NAMES:
        path = Path(directory) / f"{name}{SUFFIX}"
        if path.exists():
            found[name] = load_model(path)
    return found


def default_models_dir() -> Path:
    return Path(__file__).resolve().parent / "models"


class Perceiver:
    """Frame in, :class:`SceneEstimate` out. See the module docstring for the pipeline.

    ``models``: a dict as :func:`load_models` returns (``None``: load whatever
    ``perception/models`` holds; ``{}``: geometry only).
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        mount: CameraMount | None = None,
        detector: Any = None,
        grouping: str = "world",
        group_params: GroupParams | None = None,
        models: dict[str, Any] | None = None,
        target: str | tuple[float, float] = "nearest",
        robot_radius: float = 0.25,
    ) -> None:
        if grouping not in GROUPINGS:
            raise ValueError(f"unknown grouping {grouping!r}; choose one of {GROUPINGS}")
        self.models = load_models(default_models_dir()) if models is None else dict(models)
        self.projector = GroundProjector(
            intrinsics, mount or CameraMount(), self.models.get("orientation")
        )
        if detector is None:
            from perception.detector import KeypointDetector

            detector = KeypointDetector()
        self.detector = detector
        if grouping == "crf" and "crf" not in self.models:
            raise ValueError("grouping='crf' needs a trained CRF: run `fjoin train perception`")
        self.grouping = grouping
        self.group_params = group_params or GroupParams()
        self.target = _check_target(target)
        self.robot_radius = robot_radius
        joint = self.models.get("joint")
        encoder = getattr(getattr(joint, "features_", None), "orientation", None)
        # The people's learned facings can stand in for the joint encoding's own regressor
        # only when it is the same regressor (``fjoin train perception`` ships one for both).
        self._shared_view_yaw = same_regressor(self.projector.orientation, encoder)

    # -- entry points --------------------------------------------------------------------------
    def perceive(
        self,
        frame: EgoFrame,
        rng: np.random.Generator,
        target: str | tuple[float, float] | None = None,
    ) -> SceneEstimate:
        """Detect keypoints in a rendered frame and estimate the scene."""
        detections = self.detector.detect(frame, rng)
        return self.from_detections(detections, frame.depth, target)

    def from_detections(
        self,
        detections: Detections,
        depth: np.ndarray | None = None,
        target: str | tuple[float, float] | None = None,
    ) -> SceneEstimate:
        """Estimate the scene from detected poses (and a depth image aligned with them)."""
        if depth is not None:
            depth = np.asarray(depth)
            w, h = detections.image_size
            if depth.shape != (h, w):
                raise ValueError(f"depth is {depth.shape} but the poses' image is {h} x {w}")
        people = self.projector.estimate_all(detections.poses, depth)
        groups = self._groups(people, detections)
        chosen = self._choose(groups, self.target if target is None else _check_target(target))
        grouped = {m for g in groups for m in g.members}
        outliers = [i for i in range(len(people)) if i not in grouped]
        return SceneEstimate(people, groups, outliers, chosen, detections)

    # -- steps -----------------------------------------------------------------------------
    def _groups(self, people: list[PersonEstimate], detections: Detections) -> list[GroupSeen]:
        if len(people) < 2:
            return []
        xy = np.array([p.position for p in people])
        yaw = np.array([p.yaw for p in people])
        if self.grouping == "crf":
            return self._crf_group(people, xy, yaw, detections)
        found = detect(xy[:, 0], xy[:, 1], yaw, self.group_params)
        return [
            self._describe(people, [int(m) for m in g.members], g.center, "world-frame")
            for g in found.groups
        ]

    def _crf_group(self, people, xy, yaw, detections) -> list[GroupSeen]:
        kp = np.stack([p.pose.keypoints for p in people])
        labels = self.models["crf"].predict([Group(kp, detections.image_size)])[0]
        members = [i for i, lab in enumerate(labels) if lab == "G"]
        if len(members) < 2:
            return []
        # The o-space centre: where the members' votes meet (a stride in front of each).
        votes = xy[members] + 0.6 * np.stack([np.cos(yaw[members]), np.sin(yaw[members])], 1)
        return [self._describe(people, members, votes.mean(axis=0), "crf")]

    def _describe(
        self, people: list[PersonEstimate], members: list[int], center: np.ndarray, grouping: str
    ) -> GroupSeen:
        center = np.asarray(center, dtype=float)
        xy = np.array([people[m].position for m in members])
        yaw = np.array([people[m].yaw for m in members])
        confidence = float(np.mean([people[m].confidence for m in members]))
        spots = joining_spots(xy, center, robot_radius=self.robot_radius)
        formation = recognise(xy, yaw, center)
        methods = {"grouping": grouping, "formation": "geometry", "view_angle": "geometry"}
        formation_confidence = confidence
        widest = math.atan2(spots[0, 1] - center[1], spots[0, 0] - center[0])
        check = formation if formation != "other" else "circle"
        angle = viewing_angle(check, center, widest, (0.0, 0.0))
        view = viewing_bin(check, angle)
        if formation in PAPER_FORMATIONS and "joint" in self.models:
            formation, view = split_joint_label(self._classify_joint([people[m] for m in members]))
            methods["formation"] = methods["view_angle"] = "svm"
        return GroupSeen(
            members,
            center,
            ring_radius(xy, center),
            spots,
            formation,
            formation_confidence,
            angle,
            view,
            confidence,
            methods,
        )

    def _classify_joint(self, members: list[PersonEstimate]) -> str:
        """The paper's joint formation + viewing-angle SVM on the members' keypoints: one
        decision for both.

        The members' learned view-relative facings and single-pose encodings go along with
        their keypoints, so that the geometric encoding runs neither the orientation regressor
        nor the encoding a second time (the same regressor and function gave them, so the
        features are the same). ``predict`` only: with 27 classes,
        calibrated probabilities cost several milliseconds a frame, over the Perceiver's
        budget; the formation's confidence stays the members' mean pose confidence.
        """
        keypoints = np.stack([p.pose.keypoints for p in members])
        view_yaw = [p.view_yaw for p in members]
        known = self._shared_view_yaw and all(v is not None for v in view_yaw)
        encoding = [p.pose_encoding for p in members]
        group = Group(
            keypoints,
            view_yaw=np.array(view_yaw, dtype=float) if known else None,
            pose_encoding=None if any(e is None for e in encoding) else np.stack(encoding),
        )
        return str(self.models["joint"].predict([group])[0])

    def _choose(self, groups: list[GroupSeen], target: str | tuple[float, float]) -> int | None:
        if not groups:
            return None
        if isinstance(target, tuple):
            d = [math.hypot(g.center[0] - target[0], g.center[1] - target[1]) for g in groups]
            return int(np.argmin(d))
        seen = [i for i, g in enumerate(groups) if g.confidence >= WELL_SEEN] or list(
            range(len(groups))
        )
        return min(seen, key=lambda i: float(np.hypot(*groups[i].center)))


def same_regressor(a: Any, b: Any) -> bool:
    """Whether two fitted orientation regressors (bare or in a ``FrozenEstimator``) hold the
    same scaler and network weights, so give the same predictions."""
    a, b = (getattr(r, "estimator", r) for r in (a, b))
    if a is None or b is None:
        return False
    if a is b:
        return True
    try:
        arrays_a = [a.scaler_.mean_, a.scaler_.scale_, *a.mlp_.coefs_, *a.mlp_.intercepts_]
        arrays_b = [b.scaler_.mean_, b.scaler_.scale_, *b.mlp_.coefs_, *b.mlp_.intercepts_]
        same_net = (a.mlp_.activation, a.mlp_.out_activation_) == (
            b.mlp_.activation,
            b.mlp_.out_activation_,
        )
    except AttributeError:
        return False
    return (
        type(a) is type(b)
        and same_net
        and len(arrays_a) == len(arrays_b)
        and all(
            x.shape == y.shape and np.array_equal(x, y)
            for x, y in zip(arrays_a, arrays_b, strict=True)
        )
    )


def _check_target(target: Any) -> str | tuple[float, float]:
    if target == "nearest":
        return "nearest"
    try:
        x, y = (float(v) for v in target)
    except (TypeError, ValueError):
        raise ValueError(f"target must be 'nearest' or a point (x, y), got {target!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"target point must be finite, got {target!r}")
    return (x, y)
