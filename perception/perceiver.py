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
5. **Formation and viewing angle**: the paper's SVMs on the members' keypoints when the
   geometry says the group is one of the paper's four: the formation SVM, then the angle SVM
   given that formation (the paper's cascade; ``fjoin train perception`` measured it as
   accurate as the joint SVM, 0.926 against 0.924 joint accuracy on the held-out split, at
   half the support vectors a frame), or the joint SVM (formation and angle bin in one class)
   when only it is loaded; otherwise (other shapes, no SVMs, or frames of another size than
   the camera the SVMs' encoding was trained on, :func:`svm_image_size`) the shape recognised
   from the estimated positions and orientations (:func:`fjoin_env.formations.recognise`,
   confidence: the members' mean confidence) and the viewing angle of the robot against the
   widest gap's direction. ``GroupSeen.methods`` says which decided.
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

from fjoin_env.formations import PAPER_FORMATIONS, describe_group, viewing_angle, viewing_bin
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
        self._route = svm_route(self.models)
        self._svm_size = svm_image_size(self.models, self._route)
        self._formation_onehots: dict[str, np.ndarray] = {}  # the angle SVM's formation columns
        first = self.models.get("formation" if self._route == "cascade" else "joint")
        encoder = getattr(getattr(first, "features_", None), "orientation", None)
        # The people's learned facings can stand in for the encoding's own regressor only when
        # it is the same regressor (``fjoin train perception`` ships one for all).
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
            self._describe(
                people, g.members.tolist(), g.center, "world-frame", detections.image_size
            )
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
        return [self._describe(people, members, votes.mean(axis=0), "crf", detections.image_size)]

    def _describe(
        self,
        people: list[PersonEstimate],
        members: list[int],
        center: np.ndarray,
        grouping: str,
        image_size: tuple[int, int],
    ) -> GroupSeen:
        center = np.asarray(center, dtype=float)
        # The members' values in one pass (a comprehension each would cost a call each).
        chosen, positions, yaws, confidences = [], [], [], []
        for m in members:
            person = people[m]
            chosen.append(person)
            positions.append(person.position)
            yaws.append(person.yaw)
            confidences.append(person.confidence)
        xy, yaw = np.array(positions), np.array(yaws)
        # np.mean's own sum and division, without its Python wrapper (the same number).
        confidence = float(np.add.reduce(np.array(confidences))) / len(members)
        # joining_spots, recognise and ring_radius, sharing their work on the members' ring.
        spots, formation, radius = describe_group(xy, yaw, center, self.robot_radius)
        methods = {"grouping": grouping, "formation": "geometry", "view_angle": "geometry"}
        formation_confidence = confidence
        widest = math.atan2(spots[0, 1] - center[1], spots[0, 0] - center[0])
        check = formation if formation != "other" else "circle"
        angle = viewing_angle(check, center, widest, (0.0, 0.0))
        if (
            formation in PAPER_FORMATIONS
            and self._route is not None
            and (self._svm_size is None or tuple(image_size) == self._svm_size)
        ):
            formation, view = self._classify(chosen, image_size)
            methods["formation"] = methods["view_angle"] = "svm"
        else:  # the geometry's bin only where the SVMs do not give it
            view = viewing_bin(check, angle)
        return GroupSeen(
            members,
            center,
            radius,
            spots,
            formation,
            formation_confidence,
            angle,
            view,
            confidence,
            methods,
        )

    def _classify(
        self, members: list[PersonEstimate], image_size: tuple[int, int]
    ) -> tuple[str, int]:
        """Formation and viewing-angle bin of the members from the paper's SVMs, their poses
        seen in an image of ``image_size`` (width, height) [px].

        Cascade: the formation SVM on the members' encoding, then the angle SVM on the same
        row with the predicted formation's one-hot appended - exactly the angle classifier's
        own encoding of the group with that formation (:func:`svm_route` checks that the two
        encodings agree), computed once. Joint: the 27-class SVM. The members' learned
        view-relative facings, single-pose encodings and pose boxes go along with their
        keypoints, so that the encoding runs neither the orientation regressor nor the
        single-pose encoding nor the boxes a second time (the same regressor and functions
        gave them: the features are the same). Decisions only: calibrated probabilities
        would cost milliseconds a frame, so the formation's confidence stays the members'
        mean pose confidence.
        """
        keypoints, view_yaw, encoding, boxes = [], [], [], []
        all_encoded = all_boxed = True
        for p in members:  # one pass (a comprehension and an any() each cost calls)
            keypoints.append(p.pose.keypoints)
            view_yaw.append(p.view_yaw)
            encoding.append(p.pose_encoding)
            boxes.append(p.pose_box)
            all_encoded = all_encoded and p.pose_encoding is not None
            all_boxed = all_boxed and p.pose_box is not None
        known = self._shared_view_yaw and None not in view_yaw  # floats or None: `in` is safe
        group = Group(
            np.array(keypoints),  # np.stack, cheaper
            image_size,
            view_yaw=np.array(view_yaw, dtype=float) if known else None,
            pose_encoding=np.array(encoding) if all_encoded else None,
            pose_boxes=np.array(boxes) if all_boxed else None,
        )
        if self._route == "joint":
            return split_joint_label(self.models["joint"].predict([group])[0])
        formation_svm, angle_svm = self.models["formation"], self.models["angle"]
        row = formation_svm.features_.transform([group])
        kind = str(formation_svm.classes_[formation_svm.compiled().predict_index(row)[0]])
        onehot = self._formation_onehots.get(kind)
        if onehot is None:
            onehot = np.array([[f == kind for f in angle_svm.features_.formations]], dtype=float)
            self._formation_onehots[kind] = onehot
        row = np.concatenate([row, onehot], axis=1)
        return kind, int(angle_svm.classes_[angle_svm.compiled().predict_index(row)[0]])

    def _choose(self, groups: list[GroupSeen], target: str | tuple[float, float]) -> int | None:
        if not groups:
            return None
        if isinstance(target, tuple):
            d = [math.hypot(g.center[0] - target[0], g.center[1] - target[1]) for g in groups]
            return int(np.argmin(d))
        seen = [i for i, g in enumerate(groups) if g.confidence >= WELL_SEEN] or list(
            range(len(groups))
        )
        if len(seen) == 1:  # the usual frame: no distance to compare
            return seen[0]
        return min(seen, key=lambda i: float(np.hypot(*groups[i].center)))


def svm_image_size(models: dict[str, Any], route: str | None) -> tuple[int, int] | None:
    """The image size (width, height) [px] the SVMs of ``route`` read keypoints in: their
    encoding's ground regressor was trained on that camera. ``None``: any size (no such
    regressor, or no SVMs). On frames of another size geometry decides instead."""
    first = models.get("formation" if route == "cascade" else "joint") if route else None
    ground = getattr(getattr(first, "features_", None), "ground", None)
    ground = getattr(ground, "estimator", ground)  # a FrozenEstimator holds the regressor
    size = getattr(ground, "image_size", None)
    return None if size is None else (int(size[0]), int(size[1]))


def svm_route(models: dict[str, Any]) -> str | None:
    """Which of the loaded SVMs decide formation and angle: ``"cascade"`` (formation, then
    angle) when both are loaded and the angle SVM's encoding is the formation SVM's with the
    formation one-hot appended (same encoding, parameters and regressors); else ``"joint"``
    when the joint SVM is loaded; else ``None`` (geometry decides)."""
    formation_svm, angle_svm = models.get("formation"), models.get("angle")
    if formation_svm is not None and angle_svm is not None:
        ff = getattr(formation_svm, "features_", None)
        fa = getattr(angle_svm, "features_", None)
        keys = ("encoding", "max_people", "label_encoding", "formations", "camera")
        if (
            ff is not None
            and fa is not None
            and not ff.formation_feature
            and fa.formation_feature
            and all(getattr(ff, k) == getattr(fa, k) for k in keys)
            and fa.n_output_features_ == ff.n_output_features_ + len(fa.formations)
            and _same_or_none(ff.orientation, fa.orientation)
            and _same_or_none(getattr(ff, "ground", None), getattr(fa, "ground", None))
        ):
            return "cascade"
    return "joint" if "joint" in models else None


def _same_or_none(a: Any, b: Any) -> bool:
    return (a is None and b is None) or same_regressor(a, b)


def same_regressor(a: Any, b: Any) -> bool:
    """Whether two fitted regressors (orientation or ground, bare or in a ``FrozenEstimator``)
    have the same parameters, scaler and network weights, so give the same predictions."""
    a, b = (getattr(r, "estimator", r) for r in (a, b))
    if a is None or b is None:
        return False
    if a is b:
        return True
    if type(a) is not type(b) or a.get_params() != b.get_params():
        return False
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
