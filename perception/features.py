"""The paper's feature encoding of detected poses, as a scikit-learn transformer.

The paper (Barua et al., section "Feature selection") feeds its classifiers "the list of key
point coordinates along with their labels", each keypoint's PoseNet confidence binned into four
labels: low [0, 0.25), medium [0.25, 0.5), high [0.5, 0.75) and very high [0.75, 1].

A *group* is the poses of the people the classifier looks at (one F-formation's members), left
to right, with the size of the image they were found in (:class:`Group`). :class:`PoseFeatures`
turns a list of groups into a fixed-length matrix:

Normalisation (documented here once, used everywhere):
    coordinates are taken relative to the *group's bounding box*: the box around every keypoint
    of the group scored at least ``0.25`` (medium or better; all finite keypoints if none is).
    ``x' = (x - box_centre_x) / box_height`` and ``y' = (y - box_centre_y) / box_height``, so a
    group has the same encoding whether it stands 2 m or 5 m away and wherever it is in the
    image; dividing both axes by the height keeps the group's aspect (wide for side-by-side
    seen from the front, narrow when one member hides another). Values are clipped to
    [-3, 3]; a NaN coordinate or score counts as 0 (a missing keypoint, label low).

Layout (``encoding="paper"``): ``max_people`` person slots, left to right; a group with more
people keeps the ``max_people`` with the highest mean keypoint score, one with fewer leaves the
rest of the slots at zero. Each slot is ``present`` (1) + 17 x (x', y') + 17 confidence labels,
one-hot (4 each, ``label_encoding="onehot"``) or as the ordinal 0..1 (``"ordinal"``). With
``formation_feature=True`` a one-hot of the group's formation is appended (the approach-angle
classifier's extra input in the paper).

``encoding="extended"`` appends to each slot eight body-orientation descriptors that a linear
read of raw coordinates cannot form but that say which way a person faces (see
:func:`pose_descriptors`), and two group descriptors (people seen, box aspect). It is measured
against the paper's encoding by ``fjoin train perception``.

``encoding="geometric"`` keeps the slot layout but replaces the raw coordinates and labels by
what they say about the floor: each person's ground position (:func:`estimate_ground`, the
ground plane and the camera height) and body yaw (a fitted :class:`OrientationRegressor`, the
``orientation`` parameter) as offsets from the members' centroid, facing, facing against the
direction to the centroid and distance from it (``N_GEOMETRY``), plus the descriptors, the two
group descriptors and, for each pair of slots, the turn between their facings and their
distance. ``encoding="geometric_view"`` adds eight cues of how the camera sees the group as a
whole (:func:`group_view`): the camera's bearing from the centroid against the members' mean
facing - what the paper's viewing angle measures - and the line through the members.
``encoding="geometric_ring"`` adds sixteen cues of the members' ring round their o-space centre
(:func:`group_ring`): where a member the camera does not see would stand in the ring's open
side and whether the camera could see them there (behind a seen member, outside the image),
the members' spread along and across the line of sight, and the open side against the
camera's bearing. A triangle with one member hidden looks like an L-shaped pair; these tell
the two apart where the hidden place is in plain view.

Mirror images: a horizontally flipped group (:func:`mirror_group`) is as likely as the
original, which doubles training data for free (``SVMClassifier(mirror=...)``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin, TransformerMixin
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from fjoin_env.formations import PAPER_FORMATIONS
from perception.keypoints import (
    COCO_KEYPOINTS,
    KEYPOINT_INDEX,
    N_KEYPOINTS,
    Detections,
    Pose,
    sort_left_to_right,
)

CONFIDENCE_LABELS: tuple[str, ...] = ("low", "medium", "high", "very_high")
CONFIDENCE_EDGES: tuple[float, ...] = (0.25, 0.5, 0.75)  # upper edges of low, medium, high
DEFAULT_IMAGE_SIZE: tuple[int, int] = (640, 480)  # (width, height) [px], the ego camera's default
COORD_CLIP = 3.0  # [group box heights] normalised coordinates are clipped to +-this
ENCODINGS: tuple[str, ...] = ("paper", "extended", "geometric", "geometric_view", "geometric_ring")
# Encodings that need the orientation regressor (and read the ground).
GEOMETRIC_ENCODINGS: tuple[str, ...] = ("geometric", "geometric_view", "geometric_ring")
VIEW_ENCODINGS: tuple[str, ...] = ("geometric_view", "geometric_ring")  # with group_view
LABEL_ENCODINGS: tuple[str, ...] = ("onehot", "ordinal")
N_DESCRIPTORS = 8  # per-person orientation descriptors of the extended encoding
SINGLE_POSE_WIDTH = N_KEYPOINTS * 6 + N_DESCRIPTORS  # columns of single_pose_encoding
_LABEL_CODES = np.arange(len(CONFIDENCE_LABELS))
_EDGES = np.array(CONFIDENCE_EDGES)
_ONE_HOT = np.eye(len(CONFIDENCE_LABELS))  # row k: the one-hot of label k
N_GEOMETRY = 7  # per-person ground-plane features of the geometric encoding
_VIEW_NAMES = (
    "view_cos", "view_sin", "view_fold", "facing_agreement",
    "line_cos2", "line_sin2", "span", "range",
)  # fmt: skip
# Where in the open side an unseen member is looked for: the middle and a mirror pair round it
# (group_ring orders the pair, so these three fractions are what it is written for).
RING_CANDIDATES = (0.25, 0.5, 0.75)
_RING_NAMES = (
    *(f"hidden{k}_{q}" for k in range(len(RING_CANDIDATES)) for q in ("sep", "outside")),
    "open_fraction", "depth_spread", "lateral_spread", "ring_radius",
    "open_cos", "open_sin", "open_fold", "facing_side_cos", "facing_side_sin", "facing_side",
)  # fmt: skip
RING_REACH = 0.75  # [m] how far ahead of a member the o-space centre is taken (a ring radius)
_TWO_PI = 2.0 * math.pi
_PAIRS = ((0, 1), (0, 2), (1, 2))
_PAIR_FIRST = np.array([a for a, _ in _PAIRS])
_PAIR_SECOND = np.array([b for _, b in _PAIRS])
# _PAIRS lists the pairs among the first slots first, so a group of n people has a prefix of
# them: _PAIRS_PRESENT[n] long (n at most 3, the slots the pairs cover).
_PAIRS_PRESENT = tuple(sum(b < n for _, b in _PAIRS) for n in range(4))
assert all((_PAIR_SECOND[:k] < n).all() for n, k in enumerate(_PAIRS_PRESENT))
_GEOMETRY_NAMES = ("dx", "dy", "yaw_cos", "yaw_sin", "off_centre_cos", "off_centre_sin", "radius")

_NOSE, _L_EYE, _R_EYE = (
    KEYPOINT_INDEX["nose"],
    KEYPOINT_INDEX["left_eye"],
    KEYPOINT_INDEX["right_eye"],
)
_L_EAR, _R_EAR = KEYPOINT_INDEX["left_ear"], KEYPOINT_INDEX["right_ear"]
_L_SHO, _R_SHO = KEYPOINT_INDEX["left_shoulder"], KEYPOINT_INDEX["right_shoulder"]
_L_HIP, _R_HIP = KEYPOINT_INDEX["left_hip"], KEYPOINT_INDEX["right_hip"]
# Each keypoint's mirror twin: left_x <-> right_x, the nose itself.
_MIRROR = np.array(
    [
        KEYPOINT_INDEX[name.replace("left_", "@").replace("right_", "left_").replace("@", "right_")]
        for name in COCO_KEYPOINTS
    ]
)


@dataclass(frozen=True)
class Group:
    """The poses a classifier looks at: ``keypoints (n, 17, 3)`` left to right, image size."""

    keypoints: np.ndarray
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE  # (width, height) [px]
    formation: str | None = None  # known or predicted formation, for the angle classifier
    # Each pose's view-relative body yaw [rad] as the encoding's OrientationRegressor predicts
    # it, when the caller already has it (the Perceiver does): the geometric encoding then
    # skips the regressor. It must be that regressor's output, or the encoding changes.
    view_yaw: np.ndarray | None = None
    # Each pose's single_pose_encoding row, when the caller already has it (the Perceiver
    # does, for the orientation regressor): the encodings then reuse it. It must be that
    # function's output for these keypoints.
    pose_encoding: np.ndarray | None = None
    # Each pose's own box (x0, y0, x1, y1) [px] as pose_boxes gives it, when the caller
    # already has it (the Perceiver does, from the single-pose encoding): the extended and
    # geometric encodings then reuse it. It must be that function's output for these poses.
    pose_boxes: np.ndarray | None = None

    def __post_init__(self) -> None:
        kp = np.asarray(self.keypoints, dtype=np.float64)
        if kp.ndim == 2:
            kp = kp[None]
        if kp.ndim != 3 or kp.shape[1:] != (N_KEYPOINTS, 3):
            raise ValueError(
                f"a group's keypoints must be (n, {N_KEYPOINTS}, 3) x, y, score; got {kp.shape}"
            )
        width, height = (int(v) for v in self.image_size)
        if width <= 0 or height <= 0:
            raise ValueError(f"image_size must be positive (width, height), got {self.image_size}")
        object.__setattr__(self, "keypoints", kp)
        object.__setattr__(self, "image_size", (width, height))
        if self.view_yaw is not None:
            view_yaw = np.asarray(self.view_yaw, dtype=np.float64).reshape(-1)
            if len(view_yaw) != len(kp):
                raise ValueError(f"{len(kp)} poses but {len(view_yaw)} view yaws")
            object.__setattr__(self, "view_yaw", view_yaw)
        if self.pose_encoding is not None:
            encoding = np.asarray(self.pose_encoding, dtype=np.float64)
            if encoding.shape != (len(kp), SINGLE_POSE_WIDTH):
                raise ValueError(
                    f"pose_encoding must be ({len(kp)}, {SINGLE_POSE_WIDTH}) for {len(kp)} poses, "
                    f"got {encoding.shape}"
                )
            object.__setattr__(self, "pose_encoding", encoding)
        if self.pose_boxes is not None:
            boxes = np.asarray(self.pose_boxes, dtype=np.float64)
            if boxes.shape != (len(kp), 4):
                raise ValueError(
                    f"pose_boxes must be ({len(kp)}, 4) for {len(kp)} poses, got {boxes.shape}"
                )
            object.__setattr__(self, "pose_boxes", boxes)

    def __len__(self) -> int:
        return len(self.keypoints)


GroupLike = Group | Detections | np.ndarray | Sequence[Pose]


def as_group(
    item: GroupLike,
    image_size: tuple[int, int] | None = None,
    formation: str | None = None,
) -> Group:
    """Coerce Detections, a list of Pose, an ``(n, 17, 3)`` array or a Group into a Group.

    Arrays and pose lists are sorted left to right, as :class:`Detections` already is.
    ``image_size`` is used where the item does not carry one (default 640 x 480).
    """
    # tuple() takes a list or array too; Group checks that it holds two positive numbers.
    size = DEFAULT_IMAGE_SIZE if image_size is None else cast("tuple[int, int]", tuple(image_size))
    if isinstance(item, Group):
        if formation is None:
            return item
        return Group(
            item.keypoints,
            item.image_size,
            formation,
            item.view_yaw,
            item.pose_encoding,
            item.pose_boxes,
        )
    if isinstance(item, Detections):
        return Group(item.array(), cast("tuple[int, int]", tuple(item.image_size)), formation)
    if isinstance(item, np.ndarray):
        kp = np.asarray(item, dtype=np.float64)
        if kp.ndim == 2:
            kp = kp[None]
        if kp.ndim != 3 or kp.shape[1:] != (N_KEYPOINTS, 3):
            raise ValueError(f"expected poses as (n, {N_KEYPOINTS}, 3), got an array {kp.shape}")
        poses = sort_left_to_right([Pose(k, 1.0) for k in kp])
        kp = np.stack([p.keypoints for p in poses]) if poses else kp
        return Group(kp, size, formation)
    if isinstance(item, Sequence) and all(isinstance(p, Pose) for p in item):
        poses = sort_left_to_right(list(item))
        kp = np.stack([p.keypoints for p in poses]) if poses else np.zeros((0, N_KEYPOINTS, 3))
        return Group(kp, size, formation)
    raise TypeError(
        "a group is Detections, a list of Pose, an (n, 17, 3) array or a Group; "
        f"got {type(item).__name__}"
    )


def as_groups(items: Iterable[GroupLike], image_size: tuple[int, int] | None = None) -> list[Group]:
    """:func:`as_group` over a collection."""
    return [as_group(item, image_size) for item in items]


# The per-frame path (the Perceiver) runs these on a handful of poses, where each numpy call's
# overhead outweighs its arithmetic: reductions are called as ufunc methods (``np.add.reduce``
# is ``ndarray.sum`` without its Python wrapper) and index lists are arrays made once.
_add, _max, _min = np.add.reduce, np.maximum.reduce, np.minimum.reduce
_any, _all = np.logical_or.reduce, np.logical_and.reduce


def clean_keypoints(keypoints: np.ndarray) -> np.ndarray:
    """A copy with NaN/inf coordinates zeroed and their score set to 0, scores clipped to 0..1."""
    kp = np.array(keypoints, dtype=np.float64, copy=True)
    if kp.size == 0:
        return kp
    # The checks first: most poses are clean already, and the fixes cost more than the tests.
    finite = np.isfinite(kp)
    if not np.logical_and.reduce(finite, axis=None):
        kp[~np.logical_and.reduce(finite, axis=-1)] = 0.0
    scores = kp[..., 2]
    if _min(scores, axis=None) < 0.0 or _max(scores, axis=None) > 1.0:
        kp[..., 2] = np.minimum(np.maximum(scores, 0.0), 1.0)
    return kp


def confidence_label(scores: np.ndarray) -> np.ndarray:
    """The paper's four labels as integers: 0 low, 1 medium, 2 high, 3 very high (NaN: low)."""
    s = np.asarray(scores, dtype=np.float64)
    # How many upper edges the score reaches (a NaN reaches none: low).
    low, medium, high = CONFIDENCE_EDGES
    return (s >= low).astype(np.int64) + (s >= medium) + (s >= high)


def group_box(keypoints: np.ndarray, min_score: float = CONFIDENCE_EDGES[0]) -> np.ndarray:
    """``(x0, y0, x1, y1)`` [px] of a group's keypoints scored >= ``min_score``.

    Falls back to every keypoint with a positive score, then to every keypoint; an empty group
    gives a zero box.
    """
    return _group_box(clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3)), min_score)


def _group_box(kp: np.ndarray, min_score: float = CONFIDENCE_EDGES[0]) -> np.ndarray:
    # group_box of already cleaned keypoints (n, 17, 3).
    kp = kp.reshape(-1, 3)
    if len(kp) == 0:
        return np.zeros(4)
    score = kp[:, 2]
    use = score >= min_score
    if not _any(use):
        use = score > 0.0
        if not _any(use):
            use = np.ones(len(kp), dtype=bool)
    xy = kp[use, :2]
    return np.concatenate([_min(xy, axis=0), _max(xy, axis=0)])


def normalise_group(keypoints: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Keypoint coordinates relative to the group box (module docstring): ``(n, 17, 2)``."""
    kp = clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3))
    x0, y0, x1, y1 = _group_box(kp)
    # A degenerate box (one keypoint, a lying line) would blow values up: fall back to a tenth
    # of the image height, about a person's head-to-hip at the far end of the paper's range.
    scale = y1 - y0 if y1 - y0 > 1.0 else 0.1 * float(image_size[1])
    centre = np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])
    xy = (kp[..., :2] - centre) / scale
    return np.minimum(np.maximum(xy, -COORD_CLIP), COORD_CLIP)


def pose_descriptors(keypoints: np.ndarray, min_score: float = 0.5) -> np.ndarray:
    """Eight orientation descriptors of one pose ``(17, 3)``, scale-free (in pose heights).

    0. shoulder width, signed: ``(x_left_shoulder - x_right_shoulder) / height``; positive when
       the person faces the camera (their left shoulder appears on the image's right), near 0
       in profile, negative from behind; 0 when a shoulder is not seen.
    1. the same for the hips.
    2. nose offset from the shoulders' midpoint ``/ height``: where the head points sideways.
    3. face visibility: mean score of nose and eyes (low from behind).
    4. ear balance: score of the left ear minus the right ear (which profile is seen).
    5. eye balance: the same for the eyes.
    6. the pose's height over its width: a profile (narrow) against a frontal (wide) view.
    7. fraction of keypoints scored >= ``min_score`` (how much of the person is seen).

    ``height`` and ``width`` are the extent of the keypoints scored >= ``min_score`` (of every
    scored one when fewer than two are; 1 px at least). :func:`pose_descriptors_batch` does
    the same for many poses at once.
    """
    return pose_descriptors_batch(np.asarray(keypoints).reshape(1, N_KEYPOINTS, 3), min_score)[0]


def pose_descriptors_batch(keypoints: np.ndarray, min_score: float = 0.5) -> np.ndarray:
    """:func:`pose_descriptors` of poses ``(n, 17, 3)``: ``(n, 8)``, vectorised over poses."""
    return _descriptors(
        clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3)), min_score
    )


# The keypoints the descriptors read, gathered in one indexing: left shoulder and hip, right
# shoulder and hip, nose, left ear and eye, right ear and eye.
_DESCRIBED = np.array([_L_SHO, _L_HIP, _R_SHO, _R_HIP, _NOSE, _L_EAR, _L_EYE, _R_EAR, _R_EYE])


def _descriptors(kp: np.ndarray, min_score: float = 0.5) -> np.ndarray:
    # pose_descriptors_batch of already cleaned keypoints (n, 17, 3).
    score = kp[..., 2]
    good = score >= min_score
    n_good = _add(good, axis=1)
    fallback = _min(n_good, axis=None, initial=N_KEYPOINTS) < 2
    if fallback:
        use = np.where((n_good >= 2)[:, None], good, score > 0.0)
        enough = _add(use, axis=1) >= 2
    else:  # the usual case: every pose has two confident keypoints, so is ``enough``
        use = good
    # Unused keypoints at +-inf leave the extremes to the used ones (an empty set gives
    # -inf, which the 1 px floor and ``enough`` replace). Columns: width, height.
    seen = use[..., None]
    extent = _max(np.where(seen, kp[..., :2], -np.inf), axis=1) - _min(
        np.where(seen, kp[..., :2], np.inf), axis=1
    )
    extent = np.maximum(extent, 1.0)
    if fallback:
        extent = np.where(enough[:, None], extent, 1.0)
    width, height = extent[:, 0], extent[:, 1]
    picked = kp[:, _DESCRIBED]  # (n, 9, 3), columns as _DESCRIBED names them
    x, s = picked[..., 0], picked[..., 2]
    ok = s >= min_score
    out = np.empty((len(kp), N_DESCRIPTORS))
    # Shoulders and hips: left minus right.
    out[:, 0:2] = np.where(ok[:, 0:2] & ok[:, 2:4], (x[:, 0:2] - x[:, 2:4]) / height[:, None], 0.0)
    left, right = ok[:, 0], ok[:, 2]  # the shoulders
    shoulders_x = np.where(
        left & right, (x[:, 0] + x[:, 2]) / 2.0, np.where(left, x[:, 0], x[:, 2])
    )
    out[:, 2] = np.where(ok[:, 4] & (left | right), (x[:, 4] - shoulders_x) / height, 0.0)
    out[:, 3] = (s[:, 4] + s[:, 6] + s[:, 8]) / 3.0  # nose and eyes
    out[:, 4:6] = s[:, 5:7] - s[:, 7:9]  # ears, eyes: left minus right
    out[:, 6] = np.where(enough, height / width, 0.0) if fallback else height / width
    out[:, 7] = n_good / N_KEYPOINTS
    return out


def pose_boxes(keypoints: np.ndarray, min_score: float = CONFIDENCE_EDGES[0]) -> np.ndarray:
    """:func:`group_box` of each pose ``(n, 17, 3)`` on its own: ``(n, 4)``, vectorised."""
    return _pose_boxes(
        clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3)), min_score
    )


def _pose_boxes(kp: np.ndarray, min_score: float = CONFIDENCE_EDGES[0]) -> np.ndarray:
    # pose_boxes of already cleaned keypoints (n, 17, 3).
    score = kp[..., 2]
    # The same fallbacks as group_box: keypoints >= min_score, else any scored, else all.
    use = score >= min_score
    fallback = ~_any(use, axis=1)
    if _any(fallback, axis=None):
        use[fallback] = (score > 0.0)[fallback]
        use[~_any(use, axis=1)] = True
    seen = use[..., None]
    box = np.empty((len(kp), 4))
    _min(np.where(seen, kp[..., :2], np.inf), axis=1, out=box[:, :2])
    _max(np.where(seen, kp[..., :2], -np.inf), axis=1, out=box[:, 2:])
    return box


def _known(groups: list[Group], slots: list[np.ndarray], name: str) -> np.ndarray | None:
    # A per-pose cache (view_yaw, pose_encoding, pose_boxes) of the kept poses, if every group
    # has it.
    if not groups or any(getattr(g, name) is None for g in groups):
        return None
    values = [_take(getattr(g, name), k) for g, k in zip(groups, slots, strict=True)]
    return values[0] if len(values) == 1 else np.concatenate(values)


def _take(values: np.ndarray, rows: np.ndarray) -> np.ndarray:
    # values[rows], without the copy when rows keeps every row in order (_slot_indices of a
    # group no larger than its slots); the callers do not write into the result.
    return values if len(rows) == len(values) else values[rows]


def _select_slots(kp: np.ndarray, max_people: int) -> np.ndarray:
    # Keep the best-seen people, then restore left-to-right order (input order).
    return kp[_slot_indices(kp, max_people)]


def _slot_indices(kp: np.ndarray, max_people: int) -> np.ndarray:
    if len(kp) <= max_people:
        return np.arange(len(kp))
    mean_score = clean_keypoints(kp)[:, :, 2].mean(axis=1)
    return np.sort(np.argsort(-mean_score, kind="stable")[:max_people])


# scikit-learn has no type information: mypy cannot see _SetOutputMixin's class keyword.
class PoseFeatures(TransformerMixin, BaseEstimator, auto_wrap_output_keys=None):  # type: ignore[call-arg]
    """Groups of poses -> fixed-length feature vectors (the paper's encoding by default).

    (``auto_wrap_output_keys=None``: ``transform`` returns its array as it is, without
    scikit-learn's ``set_output`` wrapper, which costs more than encoding one group.)

    Parameters
    ----------
    encoding : one of :data:`ENCODINGS` (see the module docstring).
    max_people : person slots; 3 covers the paper's formations (a triangle has three members).
    label_encoding : "onehot" (4 columns per keypoint) or "ordinal" (one column, 0..1).
    formation_feature : append a one-hot of each group's ``formation`` (it must be set).
    formations : the formation names of that one-hot, in column order.
    orientation : a fitted :class:`OrientationRegressor` (wrap it in
        ``sklearn.frozen.FrozenEstimator`` so that ``clone`` keeps it fitted); the geometric
        encoding needs it.
    camera : the camera of the ground-plane estimate (default :class:`GroundCamera`).
    ground : a fitted :class:`GroundRegressor` (in a ``FrozenEstimator``) for the geometric
        encodings' ground positions; ``None``: the ground-plane estimate.
    """

    def __init__(
        self,
        encoding: str = "paper",
        max_people: int = 3,
        label_encoding: str = "onehot",
        formation_feature: bool = False,
        formations: tuple[str, ...] = PAPER_FORMATIONS,
        orientation: Any = None,
        camera: GroundCamera | None = None,
        ground: Any = None,
    ) -> None:
        self.encoding = encoding
        self.max_people = max_people
        self.label_encoding = label_encoding
        self.formation_feature = formation_feature
        self.formations = formations
        self.orientation = orientation
        self.camera = camera
        self.ground = ground

    def _check_params(self) -> None:
        if self.encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {ENCODINGS}, got {self.encoding!r}")
        if self.label_encoding not in LABEL_ENCODINGS:
            raise ValueError(
                f"label_encoding must be one of {LABEL_ENCODINGS}, got {self.label_encoding!r}"
            )
        if not isinstance(self.max_people, (int, np.integer)) or self.max_people < 1:
            raise ValueError(f"max_people must be a positive int, got {self.max_people!r}")
        if self.formation_feature and not self.formations:
            raise ValueError("formation_feature=True needs a non-empty formations tuple")
        if self._geometric() and self.orientation is None:
            raise ValueError(
                f"encoding={self.encoding!r} needs "
                "orientation=FrozenEstimator(OrientationRegressor)"
            )

    def fit(self, X: Sequence[GroupLike], y: Any = None) -> PoseFeatures:
        """Check the parameters and the input; the encoding itself learns nothing."""
        self._check_params()
        groups = as_groups(X)
        if not groups:
            raise ValueError("PoseFeatures.fit needs at least one group")
        self.feature_names_ = self._feature_names()
        self.n_output_features_ = len(self.feature_names_)
        return self

    def transform(self, X: Sequence[GroupLike]) -> np.ndarray:
        """Encode each group into one row; shape ``(len(X), n_output_features_)``."""
        _fitted(self, "n_output_features_")
        groups = as_groups(X)
        out = np.zeros((len(groups), self.n_output_features_))
        slots = [_slot_indices(g.keypoints, int(self.max_people)) for g in groups]
        kept = [_take(g.keypoints, k) for g, k in zip(groups, slots, strict=True)]
        sizes = [len(k) for k in kept]
        # Everything per pose is computed once for all poses of all groups (one call each
        # costs about as much as a call for one pose). clean_keypoints copies.
        allkp = (
            clean_keypoints(kept[0] if len(kept) == 1 else np.concatenate(kept))
            if sum(sizes)
            else np.zeros((0, N_KEYPOINTS, 3))
        )
        per_pose: dict[str, np.ndarray] = {}
        encoding = _known(groups, slots, "pose_encoding")
        if self._raw():
            per_pose["labels"] = confidence_label(allkp[..., 2])
        if self.encoding != "paper":
            # single_pose_encoding ends with the descriptors of the same cleaned keypoints.
            per_pose["descriptors"] = (
                _descriptors(allkp) if encoding is None else encoding[:, -N_DESCRIPTORS:]
            )
            boxes = _known(groups, slots, "pose_boxes")
            per_pose["boxes"] = _pose_boxes(allkp) if boxes is None else boxes
        if self._geometric():
            per_pose["ground"], per_pose["yaw"] = self._pose_geometry(
                allkp, groups, sizes, _known(groups, slots, "view_yaw"), encoding, per_pose["boxes"]
            )
        at = 0
        for row, (group, n) in enumerate(zip(groups, sizes, strict=True)):
            mine = {name: values[at : at + n] for name, values in per_pose.items()}
            self._encode_into(out[row], group, allkp[at : at + n], mine)
            at += n
        return out

    def _pose_geometry(
        self,
        allkp: np.ndarray,
        groups: list[Group],
        sizes: list[int],
        view_yaw: np.ndarray | None,
        encoding: np.ndarray | None,
        boxes: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        # One regressor call for every pose of every group when they share an image size.
        if len({g.image_size for g in groups}) <= 1:
            size = groups[0].image_size if groups else DEFAULT_IMAGE_SIZE
            if len(allkp) and hasattr(self.ground, "_predict_clean"):
                # ``allkp`` is clean and its boxes known: the ground regressor need not
                # clean or box them again (pose_geometry's numbers, fewer calls).
                ground = _finite_ground(self.ground._predict_clean(allkp, size, encoding, boxes))
                return ground, _facings(ground, allkp, self.orientation, view_yaw, encoding)
            return pose_geometry(
                allkp, size, self.orientation, self.camera, view_yaw, self.ground, encoding
            )
        ground, yaw, at = np.zeros((len(allkp), 2)), np.zeros(len(allkp)), 0
        for g, n in zip(groups, sizes, strict=True):
            ground[at : at + n], yaw[at : at + n] = pose_geometry(
                allkp[at : at + n],
                g.image_size,
                self.orientation,
                self.camera,
                None if view_yaw is None else view_yaw[at : at + n],
                self.ground,
                None if encoding is None else encoding[at : at + n],
            )
            at += n
        return ground, yaw

    def __setstate__(self, state: dict[str, Any]) -> None:
        state.setdefault("ground", None)  # model files from before the ground regressor
        super().__setstate__(state)

    def get_feature_names_out(self, input_features: Any = None) -> np.ndarray:
        check_is_fitted(self, "feature_names_")
        return np.asarray(self.feature_names_, dtype=object)

    # -- encoding ----------------------------------------------------------------------------
    def _raw(self) -> bool:
        # The geometric encodings replace the raw keypoints by what they say about the floor.
        return not self._geometric()

    def _geometric(self) -> bool:
        return self.encoding in GEOMETRIC_ENCODINGS

    def _slot_width(self) -> int:
        labels = 4 if self.label_encoding == "onehot" else 1
        raw = 2 * N_KEYPOINTS + labels * N_KEYPOINTS if self._raw() else 0
        extra = N_DESCRIPTORS + 1 if self.encoding != "paper" else 0
        extra += N_GEOMETRY if self._geometric() else 0
        return 1 + raw + extra

    def _feature_names(self) -> list[str]:
        names: list[str] = []
        for slot in range(self.max_people):
            p = f"p{slot}"
            names.append(f"{p}_present")
            if not self._raw():
                pass
            elif self.label_encoding == "onehot":
                names += [f"{p}_k{k}_{axis}" for k in range(N_KEYPOINTS) for axis in ("x", "y")]
                names += [
                    f"{p}_k{k}_{lab}" for k in range(N_KEYPOINTS) for lab in CONFIDENCE_LABELS
                ]
            else:
                names += [f"{p}_k{k}_{axis}" for k in range(N_KEYPOINTS) for axis in ("x", "y")]
                names += [f"{p}_k{k}_label" for k in range(N_KEYPOINTS)]
            if self.encoding != "paper":
                names += [f"{p}_desc{d}" for d in range(N_DESCRIPTORS)] + [f"{p}_rel_height"]
            if self._geometric():
                names += [f"{p}_{g}" for g in _GEOMETRY_NAMES]
        if self.encoding != "paper":
            names += ["group_people", "group_aspect"]
        if self._geometric():
            names += [f"pair{a}{b}_{q}" for a, b in _PAIRS for q in ("cos", "sin", "dist")]
        if self.encoding in VIEW_ENCODINGS:
            names += list(_VIEW_NAMES)
        if self.encoding == "geometric_ring":
            names += list(_RING_NAMES)
        if self.formation_feature:
            names += [f"formation_{f}" for f in self.formations]
        return names

    def _encode_into(
        self, row: np.ndarray, group: Group, kp: np.ndarray, per_pose: dict[str, np.ndarray]
    ) -> None:
        # ``kp``: the group's kept, cleaned poses; ``per_pose``: their rows of transform's
        # per-pose arrays. Slots beyond the group's people stay zero.
        n = len(kp)
        slots = row[: int(self.max_people) * self._slot_width()].reshape(int(self.max_people), -1)
        box = _group_box(kp)
        box_h = max(box[3] - box[1], 1.0)
        geo = (per_pose["ground"], per_pose["yaw"]) if self._geometric() else None
        geometry, pairs = self._geometry(kp, geo)
        if n:
            slots[:n, 0] = 1.0
            at = 1
            if self._raw():
                slots[:n, at : at + 2 * N_KEYPOINTS] = normalise_group(
                    kp, group.image_size
                ).reshape(n, -1)
                at += 2 * N_KEYPOINTS
                labels = per_pose["labels"]
                if self.label_encoding == "onehot":
                    onehot = np.zeros((n, N_KEYPOINTS, 4))
                    np.put_along_axis(onehot, labels[..., None], 1.0, axis=2)
                    slots[:n, at : at + 4 * N_KEYPOINTS] = onehot.reshape(n, -1)
                    at += 4 * N_KEYPOINTS
                else:
                    slots[:n, at : at + N_KEYPOINTS] = labels / 3.0
                    at += N_KEYPOINTS
            if self.encoding != "paper":
                slots[:n, at : at + N_DESCRIPTORS] = per_pose["descriptors"]
                boxes = per_pose["boxes"]
                slots[:n, at + N_DESCRIPTORS] = (boxes[:, 3] - boxes[:, 1]) / box_h
                at += N_DESCRIPTORS + 1
            if self._geometric():
                slots[:n, at : at + N_GEOMETRY] = geometry
        at = slots.size
        if self.encoding != "paper":
            aspect = (box[2] - box[0]) / box_h if n else 0.0
            row[at : at + 2] = (len(group.keypoints) / self.max_people, aspect)
            at += 2
        if self._geometric():
            row[at : at + len(pairs)] = pairs
            at += len(pairs)
        if self.encoding in VIEW_ENCODINGS:
            if n:
                row[at : at + len(_VIEW_NAMES)] = group_view(per_pose["ground"], per_pose["yaw"])
            at += len(_VIEW_NAMES)
        if self.encoding == "geometric_ring":
            if n:
                camera = self.camera or _DEFAULT_CAMERA
                row[at : at + len(_RING_NAMES)] = group_ring(
                    per_pose["ground"], per_pose["yaw"], math.radians(camera.hfov_deg) / 2.0
                )
            at += len(_RING_NAMES)
        if self.formation_feature:
            row[at : at + len(self.formations)] = self._formation_onehot(group.formation)

    def _geometry(
        self, kp: np.ndarray, geo: tuple[np.ndarray, np.ndarray] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        # Each person on the floor (robot frame) and which way they face; then the group's
        # shape: offsets from the members' centroid, facing against the direction to it, and
        # for every pair the angle between their facings and their distance.
        pairs = np.zeros(3 * len(_PAIRS))
        if not self._geometric() or len(kp) == 0 or geo is None:
            return np.zeros((len(kp), N_GEOMETRY)), pairs
        ground, yaw = geo
        n = len(kp)
        rel = ground - _add(ground, axis=0) / n  # offsets from the members' centroid
        radius = np.hypot(rel[:, 0], rel[:, 1])
        to_centre = np.arctan2(-rel[:, 1], -rel[:, 0])
        off = np.where(radius < 0.05, 0.0, yaw - to_centre)  # a lone person: their own centre
        geometry = np.empty((n, N_GEOMETRY))
        geometry[:, 0:2] = rel
        geometry[:, 2], geometry[:, 3] = np.cos(yaw), np.sin(yaw)
        geometry[:, 4], geometry[:, 5] = np.cos(off), np.sin(off)
        geometry[:, 6] = radius
        present = _PAIRS_PRESENT[min(n, len(_PAIRS_PRESENT) - 1)]
        if present:
            a, b = _PAIR_FIRST[:present], _PAIR_SECOND[:present]
            turn = yaw[b] - yaw[a]
            apart = ground[b] - ground[a]
            grid = pairs.reshape(len(_PAIRS), 3)
            grid[:present, 0], grid[:present, 1] = np.cos(turn), np.sin(turn)
            grid[:present, 2] = np.hypot(apart[:, 0], apart[:, 1])
        return geometry, pairs

    def _formation_onehot(self, formation: str | None) -> np.ndarray:
        if formation is None:
            raise ValueError(
                "PoseFeatures(formation_feature=True) needs each group's formation; "
                "build groups with as_group(..., formation=NAME) or with_formations()"
            )
        if formation not in self.formations:
            raise ValueError(
                f"unknown formation {formation!r}; known: {', '.join(self.formations)}"
            )
        onehot = np.zeros(len(self.formations))
        onehot[list(self.formations).index(formation)] = 1.0
        return onehot


def group_view(ground: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """How the camera (at the robot frame's origin) sees a group as a whole: ``(8,)``.

    The paper's viewing angle is the camera's bearing from the o-space centre against the
    group's joining direction, and for every paper formation but face-to-face the members'
    mean facing points that way; so from the members' ground positions ``(n, 2)`` and yaws
    ``(n,)``: cosine and sine of ``rel`` = (bearing of the camera from the members' centroid)
    - (direction of their mean facing), ``|rel| / pi`` (the fold the labels use), the mean
    facing's length (near 1 side by side, near 0 face to face), for face-to-face pairs the
    line through the two members farthest apart against the bearing (cosine and sine of twice
    the angle: a line has no direction), their distance [m], and the centroid's range [m].

    Python floats throughout (as :func:`group_ring`): numpy's cost per call would outweigh
    the arithmetic on a few members.
    """
    points = np.asarray(ground, dtype=np.float64).reshape(-1, 2).tolist()
    yaws = np.asarray(yaw, dtype=np.float64).reshape(-1).tolist()
    n = len(points)
    sum_x = sum_y = cos_sum = sin_sum = 0.0
    for (x, y), a in zip(points, yaws, strict=True):
        sum_x += x
        sum_y += y
        cos_sum += math.cos(a)
        sin_sum += math.sin(a)
    cx, cy = sum_x / n, sum_y / n
    to_camera = math.atan2(-cy, -cx)
    rel = math.remainder(to_camera - math.atan2(sin_sum, cos_sum), _TWO_PI)
    line2, span = 0.0, 0.0
    if n >= 2:
        # The two members farthest apart (the first such pair in (0, 1), (0, 2), (1, 2) ...
        # order), v from the second to the first.
        best, vx, vy = -1.0, 0.0, 0.0
        for i in range(n):
            xi, yi = points[i]
            for j in range(i + 1, n):
                dx, dy = xi - points[j][0], yi - points[j][1]
                if dx * dx + dy * dy > best:
                    best, vx, vy = dx * dx + dy * dy, dx, dy
        line2 = 2.0 * (to_camera - math.atan2(vy, vx))
        span = math.hypot(vx, vy)
    return np.array(
        [
            math.cos(rel),
            math.sin(rel),
            abs(rel) / math.pi,
            math.hypot(cos_sum, sin_sum) / n,
            math.cos(line2),
            math.sin(line2),
            span,
            math.hypot(cx, cy),
        ]
    )


def group_ring(ground: np.ndarray, yaw: np.ndarray, half_fov: float) -> np.ndarray:
    """The members' ring round their o-space centre as the camera sees it: ``(16,)``.

    From the members' ground positions ``(n, 2)`` [m] and yaws ``(n,)`` [rad] in the robot
    frame (camera at the origin, looking along +x, ``half_fov`` [rad] to either side):

    * the o-space centre ``c``: the mean of the points :data:`RING_REACH` ahead of each member
      (where their facings meet for a ring of that radius); for three members the circle
      through them instead, when it lies within 0.6 m of that (positions are surer than yaws);
    * the ring's *open side*: the widest gap between the members' directions round ``c``
      (the whole circle for one member);
    * at :data:`RING_CANDIDATES` of the way through the open side, on the ring (the members'
      mean distance from ``c``, 0.4-1.2 m), a place where a member the camera does not see
      could stand (the nearer to the camera of the outer two first, the middle one, the
      farther: the same order in a mirror image); for each, ``sep``: how far [m] it lies
      sideways from the line of sight of
      the nearest seen member at least 0.2 m nearer the camera (1.5 when none is: nothing
      hides it), and ``outside``: its bearing's distance beyond the image's edge [rad]
      (positive: out of view). A triangle that shows two members and hides the third behind
      one of them has a place with a small ``sep``; an L-shaped pair whose open side the
      camera sees does not;
    * the open side's width (fraction of the circle), the members' spread along and across the
      line of sight to their centroid [m] and the ring's radius [m];
    * the camera's bearing from ``c`` against the open side's middle (cosine, sine, and its
      absolute value over pi: the fold the viewing-angle labels use) - the paper's viewing
      angle read from positions, which a triangle's mean facing (three facings nearly
      cancelling) gives poorly - and against the direction from the members' centroid to
      ``c`` (cosine, sine, and that distance [m]).

    Python floats throughout: a group has at most a few members, and numpy's cost per call
    would outweigh the arithmetic.
    """
    points = np.asarray(ground, dtype=np.float64).reshape(-1, 2).tolist()
    yaws = np.asarray(yaw, dtype=np.float64).reshape(-1).tolist()
    n = len(points)
    if n == 0:
        return np.zeros(len(_RING_NAMES))
    # The math functions as locals: a per-frame call, where each module lookup counts.
    cos, sin, atan2, hypot, remainder = math.cos, math.sin, math.atan2, math.hypot, math.remainder
    sum_x = sum_y = ahead_x = ahead_y = 0.0
    for (x, y), a in zip(points, yaws, strict=True):
        sum_x += x
        sum_y += y
        ahead_x += x + RING_REACH * cos(a)
        ahead_y += y + RING_REACH * sin(a)
    mx, my = sum_x / n, sum_y / n  # the members' centroid
    cx, cy = ahead_x / n, ahead_y / n
    if n == 3:
        cx, cy = _circumcentre_near(points, cx, cy, 0.6)
    angles = sorted([atan2(y - cy, x - cx) for x, y in points])
    if n == 1:
        radius, start, gap = RING_REACH, angles[0], _TWO_PI
    else:
        radius = 0.0
        for x, y in points:
            radius += hypot(x - cx, y - cy)
        radius = min(max(radius / n, 0.4), 1.2)
        # The widest of the gaps between neighbours and the one across +-pi, the first of
        # equal ones in that order (as argmax).
        start, gap = angles[0], angles[1] - angles[0]
        for k in range(1, n - 1):
            if angles[k + 1] - angles[k] > gap:
                start, gap = angles[k], angles[k + 1] - angles[k]
        if angles[0] + _TWO_PI - angles[-1] > gap:
            start, gap = angles[-1], angles[0] + _TWO_PI - angles[-1]
    seen = [(hypot(x, y), atan2(y, x)) for x, y in points]  # range, bearing
    places = []  # (range, sep, outside) of each candidate place
    for fraction in RING_CANDIDATES:
        at = start + fraction * gap
        qx, qy = cx + radius * cos(at), cy + radius * sin(at)
        reach, bearing = hypot(qx, qy), atan2(qy, qx)
        sep = 1.5
        for r, b in seen:
            if r < reach - 0.2:
                sideways = r * abs(remainder(bearing - b, _TWO_PI))
                if sideways < sep:
                    sep = sideways
        places.append((reach, sep, abs(bearing) - half_fov))
    # The places a quarter and three quarters of the way trade places in a mirror image (the
    # way round the ring reverses): the nearer of the two first keeps the cues mirror-free.
    near, middle, far = places if places[0][0] <= places[2][0] else places[::-1]
    depth = lateral = 0.0
    if n > 1:
        norm = max(hypot(mx, my), 1e-6)
        ux, uy = mx / norm, my / norm  # the line of sight to the centroid
        along = [x * ux + y * uy for x, y in points]
        across = [y * ux - x * uy for x, y in points]
        depth, lateral = max(along) - min(along), max(across) - min(across)
    to_camera = atan2(-cy, -cx)
    open_rel = remainder(to_camera - (start + gap / 2.0), _TWO_PI)
    vx, vy = cx - mx, cy - my
    side = hypot(vx, vy)
    side_rel = remainder(to_camera - atan2(vy, vx), _TWO_PI) if side > 1e-6 else 0.0
    return np.array(
        [near[1], near[2], middle[1], middle[2], far[1], far[2],
         gap / _TWO_PI, depth, lateral, radius,
         cos(open_rel), sin(open_rel), abs(open_rel) / math.pi,
         cos(side_rel), sin(side_rel), side]
    )  # fmt: skip


def _circumcentre_near(
    points: list[list[float]], cx: float, cy: float, within: float
) -> tuple[float, float]:
    # The centre of the circle through three points when it lies within ``within`` [m] of
    # (cx, cy); else (cx, cy) (nearly collinear points put it far away).
    (ax, ay), (bx, by), (qx, qy) = points
    d = 2.0 * (ax * (by - qy) + bx * (qy - ay) + qx * (ay - by))
    if abs(d) <= 1e-3:
        return cx, cy
    a2, b2, q2 = ax * ax + ay * ay, bx * bx + by * by, qx * qx + qy * qy
    ux = (a2 * (by - qy) + b2 * (qy - ay) + q2 * (ay - by)) / d
    uy = (a2 * (qx - bx) + b2 * (ax - qx) + q2 * (bx - ax)) / d
    return (ux, uy) if math.hypot(ux - cx, uy - cy) < within else (cx, cy)


def mirror_keypoints(keypoints: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Poses ``(n, 17, 3)`` as the horizontally flipped image shows them, still left to right.

    ``x -> width - x`` (the optical centre stays put), each left keypoint trades places with
    its right twin (a person's left shows where their right did), and the order of the people
    reverses. A mirrored group is as likely as the original; its viewing angle keeps its bin
    for every paper formation but face-to-face, whose bins change sign
    (:func:`perception.classifiers.mirror_label`).
    """
    kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, N_KEYPOINTS, 3)[::-1][:, _MIRROR]
    kp = kp.copy()
    kp[..., 0] = float(image_size[0]) - kp[..., 0]
    return kp


def mirror_group(group: GroupLike) -> Group:
    """:func:`mirror_keypoints` of a group (formation kept; known view yaws change sign)."""
    g = as_group(group)
    view_yaw = None if g.view_yaw is None else -g.view_yaw[::-1]
    return Group(mirror_keypoints(g.keypoints, g.image_size), g.image_size, g.formation, view_yaw)


def with_formations(groups: Sequence[GroupLike], formations: Sequence[str]) -> list[Group]:
    """The groups with their formation set (true labels to train, predictions to infer)."""
    if len(groups) != len(formations):
        raise ValueError(f"{len(groups)} groups but {len(formations)} formations")
    return [as_group(g, formation=str(f)) for g, f in zip(groups, formations, strict=True)]


# ----------------------------------------------------------------------------- geometry
# Height of each keypoint above the floor as a fraction of standing height (the simulator's
# skeleton, measured on rendered people; anthropometric averages for real ones). Wrists move
# with the arm pose, so they carry no height information (NaN).
KEYPOINT_HEIGHT_FRACTION = np.array(
    [0.935, 0.948, 0.948, 0.939, 0.939, 0.818, 0.818, 0.635, 0.636, np.nan, np.nan,
     0.52, 0.52, 0.275, 0.275, 0.035, 0.035]
)  # fmt: skip
MEAN_STATURE = 1.72  # [m] prior on a person's height
STATURE_PRIOR_WEIGHT = 0.3  # weight of the prior against one keypoint's equation
_TORSO = np.array([_L_SHO, _R_SHO, _L_HIP, _R_HIP])


@dataclass(frozen=True)
class GroundCamera:
    """What the ground-plane estimate needs of the camera: the ego camera's defaults."""

    hfov_deg: float = 69.0  # [deg] horizontal field of view
    height: float = 1.2  # [m] optical centre above the floor
    pitch_deg: float = 6.0  # [deg] downward tilt


_DEFAULT_CAMERA = GroundCamera()  # made once: the per-frame calls need not build one


def estimate_ground(
    keypoints: np.ndarray,
    image_size: tuple[int, int],
    camera: GroundCamera = GroundCamera(),
    min_score: float = 0.5,
) -> np.ndarray:
    """Ground position ``(x ahead, y left)`` [m] in the robot frame of each pose ``(n, 17, 3)``.

    Every confident keypoint ``k`` (score >= ``min_score``; all scored ones when fewer than
    two are) at image row ``v_k`` lies at height ``f_k * H`` (:data:`KEYPOINT_HEIGHT_FRACTION`)
    of a person of stature ``H`` standing ``D`` ahead; with the camera's height and pitch each
    gives one equation linear in ``(D, H)``: ``D = a_k H + b_k``. Weighted least squares over
    the keypoints (weights: scores) with a prior ``H ~ MEAN_STATURE`` gives ``D`` - ankles pin
    it to the ground plane, the rest scale it by the body's size - and the lateral offset
    follows from the torso's image column. Poses with no usable keypoint are NaN.
    """
    return _estimate_ground(
        clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3)),
        image_size,
        camera,
        min_score,
    )


@functools.lru_cache(maxsize=32)
def _camera_constants(camera: GroundCamera, width: int) -> tuple[float, float, float]:
    # Focal length [px], cosine and sine of the pitch: per camera, not per frame.
    fx = 0.5 * width / np.tan(np.radians(camera.hfov_deg) / 2.0)
    pitch = np.radians(camera.pitch_deg)
    return float(fx), float(np.cos(pitch)), float(np.sin(pitch))


_HEIGHT_KNOWN = np.isfinite(KEYPOINT_HEIGHT_FRACTION)
_HEIGHT_FRACTION = np.nan_to_num(KEYPOINT_HEIGHT_FRACTION)
_TORSO_MASK = np.isin(np.arange(N_KEYPOINTS), _TORSO)


def _estimate_ground(
    kp: np.ndarray, image_size: tuple[int, int], camera: GroundCamera, min_score: float
) -> np.ndarray:
    # estimate_ground of already cleaned keypoints (n, 17, 3).
    if len(kp) == 0:
        return np.full((0, 2), np.nan)
    width, height = image_size
    fx, cp, sp = _camera_constants(camera, int(width))
    usable, frac = _HEIGHT_KNOWN, _HEIGHT_FRACTION
    score = kp[:, :, 2]
    confident = score >= min_score
    use = usable & confident
    few = _add(use, axis=1) < 2
    if _any(few, axis=None):
        use = np.where(few[:, None], usable & (score > 0.0), use)
    t = (kp[:, :, 1] - 0.5 * height) / fx
    denom = t * cp + sp
    ratio = (t * sp - cp) / np.where(np.abs(denom) < 1e-6, 1e-6, denom)
    a, b = frac * ratio, -camera.height * ratio
    w2 = np.where(use, score, 0.0) ** 2
    lam2 = STATURE_PRIOR_WEIGHT**2
    # Normal equations of min sum w^2 (D - a H - b)^2 + lam^2 (H - H0)^2, per pose: the sums
    # over the keypoints here, the 2 x 2 solve per pose below.
    w2a = w2 * a
    sums = (_add(w2, axis=1), _add(w2a, axis=1), _add(w2a * a, axis=1), _add(w2 * b, axis=1),
            _add(w2a * b, axis=1))  # fmt: skip
    torso = _TORSO_MASK & confident
    cols = np.where(_any(torso, axis=1)[:, None], torso, use)  # where the torso column is read
    columns = (_add(kp[:, :, 0] * cols, axis=1), _add(cols, axis=1), _any(use, axis=1))
    # A few numbers a pose: Python floats, where numpy's cost per call would outweigh the
    # arithmetic; the same IEEE operations in the same order as on arrays, so the same bits.
    out: list[float] = []
    for s_w, s_a, s_aa, s_b, s_ab, u_sum, u_count, seen in zip(
        *(v.tolist() for v in sums + columns), strict=True
    ):
        s_aa += lam2
        s_ab -= lam2 * MEAN_STATURE
        det = s_w * s_aa - s_a * s_a
        if not (seen and abs(det) > 1e-12):
            out += (math.nan, math.nan)  # nothing usable, or a degenerate fit
            continue
        dist = (s_b * s_aa - s_a * s_ab) / det
        stature = (s_w * -s_ab + s_a * s_b) / det
        u = u_sum / max(u_count, 1)
        z_cam = dist * cp - (0.6 * stature - camera.height) * sp
        out += (dist, -(u - 0.5 * width) * z_cam / fx)
    return np.array(out).reshape(len(kp), 2)


def pose_geometry(
    keypoints: np.ndarray,
    image_size: tuple[int, int],
    orientation: Any,
    camera: GroundCamera | None = None,
    view_yaw: np.ndarray | None = None,
    ground_model: Any = None,
    pose_encoding: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ground positions ``(n, 2)`` [m] and body yaws ``(n,)`` [rad], robot frame, of poses.

    Positions from a fitted :class:`GroundRegressor` (``ground_model``), without one from
    :func:`estimate_ground` (NaN -> 0); yaws from a fitted :class:`OrientationRegressor`
    (``orientation``) and each person's bearing; ``view_yaw``, when given, is that
    regressor's output already computed (it is then not called), ``pose_encoding`` the poses'
    :func:`single_pose_encoding` (both regressors' input), likewise.
    """
    kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, N_KEYPOINTS, 3)
    if len(kp) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    if ground_model is not None:
        ground = ground_model.predict(kp, image_size, pose_encoding)
    else:
        ground = estimate_ground(kp, image_size, camera or _DEFAULT_CAMERA)
    ground = _finite_ground(ground)
    return ground, _facings(ground, kp, orientation, view_yaw, pose_encoding)


def _finite_ground(ground: np.ndarray) -> np.ndarray:
    # NaN positions (nothing scored) at 0, as np.nan_to_num(nan=0.0) ...
    if _all(np.isfinite(ground), axis=None):
        return ground  # the usual case: nothing to replace
    ground = np.where(np.isnan(ground), 0.0, ground)
    if not _all(np.isfinite(ground), axis=None):
        ground = np.nan_to_num(ground)  # ... which also clamps infinities
    return ground


def _facings(
    ground: np.ndarray,
    kp: np.ndarray,
    orientation: Any,
    view_yaw: np.ndarray | None,
    pose_encoding: np.ndarray | None,
) -> np.ndarray:
    # pose_geometry's body yaws of poses at finite ground positions.
    bearing = np.arctan2(ground[:, 1], ground[:, 0])
    if view_yaw is not None:
        relative = np.asarray(view_yaw, dtype=np.float64)
    elif pose_encoding is not None:
        relative = orientation.predict_encoded(pose_encoding)
    else:
        relative = orientation.predict(kp)
    return np.angle(np.exp(1j * (relative + bearing + np.pi)))


def single_pose_encoding(keypoints: np.ndarray) -> np.ndarray:
    """Poses ``(n, 17, 3)`` -> ``(n, 17 * 6 + 8)``: coordinates normalised to each pose's own box
    (as :func:`normalise_group` does for a group), one-hot labels and :func:`pose_descriptors`;
    the input of :class:`OrientationRegressor`. Vectorised over poses."""
    return single_pose_encoding_and_boxes(keypoints)[0]


def single_pose_encoding_and_boxes(keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`single_pose_encoding` of poses ``(n, 17, 3)`` and the :func:`pose_boxes` it
    normalised them by, ``(n, 4)`` (what :class:`Group` ``pose_boxes`` takes)."""
    kp = clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3))
    n = len(kp)
    if n == 0:
        return np.zeros((0, N_KEYPOINTS * 6 + N_DESCRIPTORS)), np.zeros((0, 4))
    score = kp[:, :, 2]
    box = _pose_boxes(kp)  # each pose's own box, as group_box gives it
    lo, hi = box[:, :2], box[:, 2:]
    box_h = hi[:, 1] - lo[:, 1]
    scale = np.where(box_h > 1.0, box_h, 0.1 * DEFAULT_IMAGE_SIZE[1])
    centre = (lo + hi) / 2.0
    xy = np.minimum(
        np.maximum((kp[..., :2] - centre[:, None, :]) / scale[:, None, None], -COORD_CLIP),
        COORD_CLIP,
    )
    # confidence_label's integers of the cleaned (finite) scores - how many upper edges each
    # reaches - and their one-hot rows, each in one call.
    onehot = _ONE_HOT[np.searchsorted(_EDGES, score, side="right")]
    desc = _descriptors(kp)
    return np.concatenate([xy.reshape(n, -1), onehot.reshape(n, -1), desc], axis=1), box


def mirror_pose_encoding(Z: np.ndarray) -> np.ndarray:
    """:func:`single_pose_encoding` rows ``(n, 17 * 6 + 8)`` of the poses as a horizontally
    flipped image shows them (:func:`mirror_keypoints`), from the rows themselves: each
    keypoint trades places with its twin, box-relative x changes sign (the box flips about
    its own centre), and of the descriptors the nose's sideways offset and the ear and eye
    balances change sign; the shoulder and hip widths (left minus right) keep theirs."""
    return np.asarray(Z, dtype=np.float64)[:, _MIRROR_COLUMNS] * _MIRROR_SIGNS


def _pose_encoding_mirror() -> tuple[np.ndarray, np.ndarray]:
    # mirror_pose_encoding as one column permutation and one sign per column.
    xy = (2 * _MIRROR[:, None] + np.arange(2)).ravel()
    labels = 2 * N_KEYPOINTS + (4 * _MIRROR[:, None] + np.arange(4)).ravel()
    descriptors = 6 * N_KEYPOINTS + np.arange(N_DESCRIPTORS)
    signs = np.concatenate(
        [
            np.tile([-1.0, 1.0], N_KEYPOINTS),
            np.ones(4 * N_KEYPOINTS),
            [1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0, 1.0],
        ]
    )
    return np.concatenate([xy, labels, descriptors]), signs


_MIRROR_COLUMNS, _MIRROR_SIGNS = _pose_encoding_mirror()


class OrientationRegressor(RegressorMixin, BaseEstimator):
    """Which way a person faces, from their pose alone: a small MLP on :func:`single_pose_encoding`.

    It predicts the *view-relative* body yaw ``theta`` (0: facing the camera, +90 deg: turned to
    their left, i.e. toward the image's right) as ``(cos, sin)``, because that is what a pose's
    appearance depends on; :meth:`predict_yaw` turns it into a yaw in the robot frame given
    the person's bearing. Train it on simulated poses with known yaw (:func:`view_relative_yaw`).

    ``mirror``: a pose flipped left to right is a person turned the other way (``-theta``), as
    likely as the original. Fitting also on every pose's twin doubles the data, and
    predicting averages the pose's ``(cos, sin)`` with its twin's turned back: on the held-out
    formation poses the median error fell from 4.5 to 3.9 deg, the 90th percentile from 15.5
    to 13.5 deg (``fjoin train perception``'s report, ``orientation``).
    """

    def __init__(self, hidden: tuple[int, ...] = (64, 32), alpha: float = 1e-3, max_iter: int = 400,
                 random_state: int = 0, mirror: bool = True) -> None:  # fmt: skip
        self.hidden = hidden
        self.alpha = alpha
        self.max_iter = max_iter
        self.random_state = random_state
        self.mirror = mirror

    def fit(self, X: np.ndarray, y: np.ndarray) -> OrientationRegressor:
        """``X`` poses ``(n, 17, 3)``, ``y`` view-relative yaw [rad] ``(n,)``."""

        Z = single_pose_encoding(X)
        theta = np.asarray(y, dtype=float).reshape(-1)
        if len(theta) != len(Z):
            raise ValueError(f"{len(Z)} poses but {len(theta)} yaws")
        if not np.isfinite(theta).all():
            raise ValueError("OrientationRegressor.fit: yaws must be finite")
        if self.mirror:
            Z, theta = np.concatenate([Z, mirror_pose_encoding(Z)]), np.concatenate([theta, -theta])
        self.scaler_, self.mlp_ = fit_scaled_mlp(
            self, Z, np.column_stack([np.cos(theta), np.sin(theta)])
        )
        return self

    def __setstate__(self, state: dict[str, Any]) -> None:
        state.setdefault("mirror", False)  # model files from before mirrored fitting
        super().__setstate__(state)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """View-relative yaw [rad] of each pose."""
        _fitted(self, "mlp_")
        if len(X) == 0:
            return np.zeros(0)
        return self.predict_encoded(single_pose_encoding(X))

    def predict_encoded(self, Z: np.ndarray) -> np.ndarray:
        """:meth:`predict` of poses already encoded by :func:`single_pose_encoding`."""
        _fitted(self, "mlp_")
        if len(Z) == 0:
            return np.zeros(0)
        Z = np.asarray(Z, dtype=np.float64)
        z = _mlp_forward(self.scaler_, self.mlp_, Z)
        if self.mirror:
            twin = _mlp_forward(self.scaler_, self.mlp_, mirror_pose_encoding(Z))
            z[:, 0] += twin[:, 0]
            z[:, 1] -= twin[:, 1]  # the twin's yaw turned back: -theta
        return np.arctan2(z[:, 1], z[:, 0])

    def predict_yaw(self, X: np.ndarray, ground_xy: np.ndarray) -> np.ndarray:
        """Body yaw [rad] in the robot frame of poses whose ground positions are known."""
        bearing = np.arctan2(ground_xy[:, 1], ground_xy[:, 0])
        return np.angle(np.exp(1j * (self.predict(X) + bearing + np.pi)))


def view_relative_yaw(body_yaw: np.ndarray, ground_xy: np.ndarray) -> np.ndarray:
    """Robot-frame yaw [rad] -> yaw relative to facing the camera (0 = facing it)."""
    bearing = np.arctan2(ground_xy[:, 1], ground_xy[:, 0])
    return np.angle(np.exp(1j * (np.asarray(body_yaw) - bearing - np.pi)))


def _fitted(estimator: Any, attribute: str) -> None:
    # check_is_fitted for the per-frame calls: scikit-learn's own inspects every attribute
    # (tens of microseconds); this reads the one that fit sets.
    if not hasattr(estimator, attribute):
        raise NotFittedError(
            f"This {type(estimator).__name__} instance is not fitted yet. Call 'fit' with "
            "appropriate arguments before using this estimator."
        )


def fit_scaled_mlp(estimator: Any, Z: np.ndarray, targets: np.ndarray) -> tuple[Any, Any]:
    """A ``StandardScaler`` and an ``MLPRegressor`` (the estimator's ``hidden``, ``alpha``,
    ``max_iter`` and ``random_state``; early stopping) fitted on ``Z`` -> ``targets``, the
    MLP compacted: what both regressors of this module fit."""
    from sklearn.neural_network import MLPRegressor
    from sklearn.preprocessing import StandardScaler

    scaler = StandardScaler().fit(Z)
    mlp = MLPRegressor(
        hidden_layer_sizes=tuple(estimator.hidden),
        alpha=estimator.alpha,
        max_iter=int(estimator.max_iter),
        random_state=estimator.random_state,
        early_stopping=True,
        n_iter_no_change=15,
    ).fit(scaler.transform(Z), targets)
    return scaler, compact_mlp(mlp)


def compact_mlp(mlp: Any) -> Any:
    """Drop what a fitted ``MLPRegressor`` keeps only to train on (Adam's moments, the early
    stopping's copy of the best weights): four fifths of its size in a model file, nothing
    that predictions read; and keep its weights at float32 precision (still float64 arrays,
    so the forward pass converts nothing): every model file that holds a copy of the network
    then compresses its weights to about half. Returns ``mlp``, changed in place."""
    mlp._optimizer = None
    for name in ("_best_coefs", "_best_intercepts"):
        if hasattr(mlp, name):
            delattr(mlp, name)
    mlp.coefs_ = [float32_precision(w) for w in mlp.coefs_]
    mlp.intercepts_ = [float32_precision(b) for b in mlp.intercepts_]
    return mlp


def float32_precision(a: np.ndarray) -> np.ndarray:
    """``a`` rounded to float32 values and kept a float64 array: what fitted weights and
    support vectors are stored as, so that their model files compress to about half."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _mlp_forward(scaler: Any, mlp: Any, Z: np.ndarray) -> np.ndarray:
    # A fitted StandardScaler and MLPRegressor applied directly: scikit-learn's input
    # validation costs milliseconds per call, far more than the arithmetic for a few people.
    if mlp.activation != "relu" or mlp.out_activation_ != "identity":
        return mlp.predict(scaler.transform(Z)).reshape(len(Z), -1)
    # In place where a fresh array is at hand: the same operations, fewer allocations.
    z = np.subtract(Z, scaler.mean_)
    z /= scaler.scale_
    last = len(mlp.coefs_) - 1
    for k, (w, b) in enumerate(zip(mlp.coefs_, mlp.intercepts_, strict=True)):
        z = z @ w
        z += b
        if k < last:
            np.maximum(z, 0.0, out=z)  # relu, MLPRegressor's default hidden activation
    return z


def ground_encoding(
    keypoints: np.ndarray,
    image_size: tuple[int, int],
    camera: GroundCamera | None = None,
    pose_encoding: np.ndarray | None = None,
) -> np.ndarray:
    """Poses ``(n, 17, 3)`` -> the input of :class:`GroundRegressor`, ``(n, 150)``:
    :func:`single_pose_encoding` (the pose's shape, in its own box), where the pose is in the
    image (its box and every keypoint, divided by the image's width and height) and the
    ground-plane estimate (:func:`estimate_ground`) as log range and bearing.
    ``pose_encoding``: the poses' single_pose_encoding when already computed."""
    kp = clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3))
    return _ground_encoding(kp, image_size, camera, pose_encoding)


def _ground_encoding(
    kp: np.ndarray,
    image_size: tuple[int, int],
    camera: GroundCamera | None = None,
    pose_encoding: np.ndarray | None = None,
    boxes: np.ndarray | None = None,
) -> np.ndarray:
    # ground_encoding of already cleaned keypoints (n, 17, 3); ``boxes``: their _pose_boxes
    # when already computed.
    n = len(kp)
    width, height = (float(v) for v in image_size)
    if n == 0:
        return np.zeros((0, N_KEYPOINTS * 8 + N_DESCRIPTORS + 6))
    plane = _estimate_ground(kp, image_size, camera or _DEFAULT_CAMERA, 0.5)
    plane = np.where(np.isnan(plane), 0.0, plane)
    reach = np.maximum(np.hypot(plane[:, 0], plane[:, 1]), 0.3)
    return np.concatenate(
        [
            single_pose_encoding(kp) if pose_encoding is None else pose_encoding,
            (_pose_boxes(kp) if boxes is None else boxes)
            / np.array([width, height, width, height]),
            np.log(reach)[:, None],
            np.arctan2(plane[:, 1], plane[:, 0])[:, None],
            kp[..., 0] / width,
            kp[..., 1] / height,
        ],
        axis=1,
    )


class GroundRegressor(RegressorMixin, BaseEstimator):
    """Where a person stands, from their keypoints alone: a small MLP on :func:`ground_encoding`.

    :func:`estimate_ground` reads the distance from the keypoints' heights and the camera's
    height and pitch, which a crouch, a hidden ankle or a table in front throws off; this
    regressor learns the range (as its logarithm) and the bearing from the whole pose, its place
    in the image and that estimate, on simulated poses with known ground positions. It is
    trained for one camera and image size (``camera``, ``image_size``) and refuses others.
    """

    def __init__(
        self,
        hidden: tuple[int, ...] = (64, 32),
        alpha: float = 1e-3,
        max_iter: int = 300,
        image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE,
        camera: GroundCamera | None = None,
        random_state: int = 0,
    ) -> None:
        self.hidden = hidden
        self.alpha = alpha
        self.max_iter = max_iter
        self.image_size = image_size
        self.camera = camera
        self.random_state = random_state

    def fit(self, X: np.ndarray, y: np.ndarray) -> GroundRegressor:
        """``X`` poses ``(n, 17, 3)``, ``y`` their ground positions ``(n, 2)`` [m], robot frame."""

        Z = ground_encoding(X, self._size(), self.camera)
        xy = np.asarray(y, dtype=float).reshape(-1, 2)
        if len(xy) != len(Z):
            raise ValueError(f"{len(Z)} poses but {len(xy)} ground positions")
        reach = np.hypot(xy[:, 0], xy[:, 1])
        if not (np.isfinite(xy).all() and (reach > 0.0).all()):
            raise ValueError("GroundRegressor.fit: ground positions must be finite and not 0")
        self.scaler_, self.mlp_ = fit_scaled_mlp(
            self, Z, np.column_stack([np.log(reach), np.arctan2(xy[:, 1], xy[:, 0])])
        )
        return self

    def predict(
        self,
        X: np.ndarray,
        image_size: tuple[int, int] | None = None,
        pose_encoding: np.ndarray | None = None,
    ) -> np.ndarray:
        """Ground positions ``(n, 2)`` [m]; NaN for a pose with no scored keypoint.

        ``image_size`` (checked against the training one) and ``pose_encoding`` (the poses'
        :func:`single_pose_encoding`, when already computed) are optional."""
        self._check_size(image_size)
        kp = np.asarray(X, dtype=np.float64).reshape(-1, N_KEYPOINTS, 3)
        if len(kp) == 0:
            return np.zeros((0, 2))
        return self._from_encoding(
            ground_encoding(kp, self._size(), self.camera, pose_encoding), kp
        )

    def _predict_clean(
        self,
        kp: np.ndarray,
        image_size: tuple[int, int] | None,
        pose_encoding: np.ndarray | None,
        boxes: np.ndarray | None,
    ) -> np.ndarray:
        # predict of cleaned keypoints (n, 17, 3) whose _pose_boxes may be known already
        # (PoseFeatures.transform's): the same positions without cleaning them again.
        self._check_size(image_size)
        if len(kp) == 0:
            return np.zeros((0, 2))
        return self._from_encoding(
            _ground_encoding(kp, self._size(), self.camera, pose_encoding, boxes), kp
        )

    def _check_size(self, image_size: tuple[int, int] | None) -> None:
        _fitted(self, "mlp_")
        if image_size is not None and (int(image_size[0]), int(image_size[1])) != self._size():
            raise ValueError(
                f"this GroundRegressor was trained on {self._size()} images, "
                f"not {tuple(image_size)}"
            )

    def _from_encoding(self, encoded: np.ndarray, kp: np.ndarray) -> np.ndarray:
        out = _mlp_forward(self.scaler_, self.mlp_, encoded)
        # exp(log range) times (cos, sin)(bearing), written into one array (np.column_stack's
        # wrapper costs more than the products for a few people).
        xy = np.empty((len(out), 2))
        xy[:, 0] = np.cos(out[:, 1])
        xy[:, 1] = np.sin(out[:, 1])
        xy *= np.exp(out[:, 0:1])
        seen = _any(kp[..., 2] > 0.0, axis=1)  # a NaN score is not > 0 either
        return xy if _all(seen, axis=None) else np.where(seen[:, None], xy, np.nan)

    def _size(self) -> tuple[int, int]:
        width, height = self.image_size
        return int(width), int(height)
