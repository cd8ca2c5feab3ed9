"""Group / outlier detection with a linear-chain CRF over the people in a frame, left to right.

The paper (section "Groups and outlier detection") reads the people of an image left to right,
``p_1 .. p_n``, and predicts a membership label ``g_i`` in {G, O} (in the group, outlier) with

    P(g_1:n | p_1:n) = alpha * exp( sum_i sum_j lambda_j f_j(p_i-1, p_i, p_i+1, g_i-1, g_i) )

where the observation feature functions ``f_j`` look at the current pose and its left and right
neighbours and one of them is the transition ``(g_i-1, g_i)``. sklearn-crfsuite realises exactly
this: every attribute of token ``i`` below is crossed with the label ``g_i`` (a state feature
``f_j(p_i-1, p_i, p_i+1, g_i)``) and the label bigrams are the transition features.

Attributes of token ``i`` (feature sets):

``"paper"``
    for the pose itself and its left (``-1:``) and right (``+1:``) neighbour: every keypoint's
    confidence label (low / medium / high / very_high, as in :mod:`perception.features`) and its
    coordinates normalised by the image size (``x / width``, ``y / height``); ``BOS`` / ``EOS``
    at the ends of the sequence, and a bias.
``"extended"``
    the paper's attributes plus, for the pose and both neighbours, the eight orientation
    descriptors of :func:`perception.features.pose_descriptors` and the apparent size and foot
    line (depth cues), and relations to each neighbour that a linear model cannot form from raw
    coordinates: the gap in own heights, the log size ratio, the foot-line difference, and
    whether each of the two faces the other (nose offset and shoulder sign times the side the
    neighbour is on). Measured against ``"paper"`` by ``fjoin train perception``.
``"geometric"``
    the extended attributes plus each person on the floor: ground position from the ground
    plane (:func:`perception.features.estimate_ground`) and body yaw from a fitted
    :class:`~perception.features.OrientationRegressor` (the ``orientation`` parameter). Each
    person casts an o-space vote ``VOTE_DISTANCE`` ahead of them (GCFF's idea); relations to
    each neighbour are the floor distance, whether each faces the other, and the distance
    between their votes; context from the whole frame (allowed in a CRF's observation
    features) is the nearest vote and person of anyone else, how many votes agree with
    this one, and the distance of this person's vote and position to the frame's o-space
    estimate (the mean of the largest set of agreeing votes) and whether they face it.
    Distances and cosines also enter discretised, so the linear model can draw thresholds.

Sequences are lists of :class:`~perception.keypoints.Detections` (already left to right),
:class:`~perception.features.Group` s or ``(n, 17, 3)`` arrays, which must then be given left
to right (as ``Detections.array()`` is)
because their labels are aligned with that order; the ``image_size`` parameter gives arrays
their image size. The fitted model is crfsuite's own binary model file (``model_bytes_``),
which is what :mod:`perception.model_io` saves: no pickle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.metrics import f1_score, precision_recall_fscore_support
from sklearn.utils.validation import check_is_fitted

from perception.features import (
    CONFIDENCE_LABELS,
    DEFAULT_IMAGE_SIZE,
    Group,
    clean_keypoints,
    confidence_label,
    group_box,
    mirror_keypoints,
    pose_descriptors,
    pose_geometry,
)
from perception.keypoints import KEYPOINT_INDEX, N_KEYPOINTS, Detections, Pose

GROUP, OUTLIER = "G", "O"
LABELS: tuple[str, ...] = (GROUP, OUTLIER)
FEATURE_SETS: tuple[str, ...] = ("paper", "extended", "geometric")
VOTE_DISTANCE = 0.8  # [m] how far ahead of a person their o-space vote lies (GCFF's idea)
_VOTE_BINS = (0.3, 0.6, 1.0, 1.5, 2.5)  # [m] edges of the discretised distances
_COS_BINS = (-0.5, 0.0, 0.5, 0.8)
_DESCRIPTOR_NAMES = (
    "shoulder_sign",
    "hip_sign",
    "nose_offset",
    "face_score",
    "ear_balance",
    "eye_balance",
    "aspect",
    "seen",
)
_NOSE = KEYPOINT_INDEX["nose"]

Sequence_ = Detections | Group | np.ndarray | Sequence[Pose]


def _as_sequence(
    item: Sequence_, image_size: tuple[int, int]
) -> tuple[np.ndarray, tuple[int, int]]:
    # Keep the given order: the labels of a training sequence are aligned with it.
    if isinstance(item, Detections):
        return item.array(), (int(item.image_size[0]), int(item.image_size[1]))
    if isinstance(item, Group):
        return item.keypoints, item.image_size
    if isinstance(item, np.ndarray):
        kp = np.asarray(item, dtype=np.float64)
        if kp.size == 0:
            return np.zeros((0, N_KEYPOINTS, 3)), image_size
        if kp.ndim != 3 or kp.shape[1:] != (N_KEYPOINTS, 3):
            raise ValueError(f"a sequence of poses must be (n, {N_KEYPOINTS}, 3), got {kp.shape}")
        return kp, image_size
    if isinstance(item, Sequence) and all(isinstance(p, Pose) for p in item):
        if not item:
            return np.zeros((0, N_KEYPOINTS, 3)), image_size
        return np.stack([p.keypoints for p in item]), image_size
    raise TypeError(
        "each sequence must be Detections, a Group, an (n, 17, 3) array or a list of Pose; "
        f"got {type(item).__name__}"
    )


def _pose_summary(kp: np.ndarray, image_size: tuple[int, int]) -> dict[str, Any]:
    """What the feature functions read of one pose (``kp`` already cleaned)."""
    width, height = image_size
    x0, y0, x1, y1 = group_box(kp)
    size = max(y1 - y0, 1.0)
    desc = pose_descriptors(kp)
    return {
        "labels": confidence_label(kp[:, 2]),
        "xy": np.column_stack([kp[:, 0] / width, kp[:, 1] / height]),
        "cx": (x0 + x1) / 2.0,
        "size_px": size,
        "size": size / height,
        "foot": y1 / height,
        "desc": desc,
        # Which way the person faces in the image: +1 right, -1 left, 0 unknown. The nose's
        # side of the shoulders says it for every view but a straight front or back one.
        "facing": float(np.sign(desc[2])) if kp[_NOSE, 2] >= 0.5 else 0.0,
    }


def _own_attributes(s: dict[str, Any], prefix: str, feature_set: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in range(N_KEYPOINTS):
        out[f"{prefix}k{k}.label"] = CONFIDENCE_LABELS[int(s["labels"][k])]
        out[f"{prefix}k{k}.x"] = float(s["xy"][k, 0])
        out[f"{prefix}k{k}.y"] = float(s["xy"][k, 1])
    if feature_set != "paper":
        for name, value in zip(_DESCRIPTOR_NAMES, s["desc"], strict=True):
            out[f"{prefix}{name}"] = float(value)
        out[f"{prefix}size"] = float(s["size"])
        out[f"{prefix}foot"] = float(s["foot"])
    return out


def _relation(me: dict[str, Any], other: dict[str, Any], side: str) -> dict[str, float]:
    # side "-1" is the left neighbour, "+1" the right one.
    direction = -1.0 if side == "-1" else 1.0
    gap = abs(other["cx"] - me["cx"]) / me["size_px"]
    toward_me = other["facing"] * -direction  # the neighbour faces back toward me
    toward_other = me["facing"] * direction
    return {
        f"{side}:gap": float(min(gap, 10.0)),
        f"{side}:log_size_ratio": float(math.log(other["size_px"] / me["size_px"])),
        f"{side}:foot_diff": float(other["foot"] - me["foot"]),
        f"{side}:faces_it": float(toward_other),
        f"{side}:it_faces_me": float(toward_me),
        f"{side}:mutual": float(toward_me * toward_other > 0),
    }


def _bin(value: float, edges: tuple[float, ...]) -> str:
    return str(int(np.searchsorted(edges, value)))


def _geometric_attributes(
    ground: np.ndarray, yaw: np.ndarray, i: int, neighbours: tuple[tuple[str, int], ...]
) -> dict[str, Any]:
    n = len(ground)
    facing = np.column_stack([np.cos(yaw), np.sin(yaw)])
    votes = ground + VOTE_DISTANCE * facing
    out: dict[str, Any] = {
        "g.range": float(np.hypot(*ground[i])),
        "g.yaw_cos": float(facing[i, 0]),
        "g.yaw_sin": float(facing[i, 1]),
    }
    for side, j in neighbours:
        d = ground[j] - ground[i]
        dist = float(np.hypot(*d))
        towards = d / max(dist, 1e-6)
        faces_it = float(facing[i] @ towards)
        it_faces_me = float(-(facing[j] @ towards))
        vote = float(np.hypot(*(votes[j] - votes[i])))
        out.update(
            {
                f"{side}:g.dist": dist,
                f"{side}:g.faces_it": faces_it,
                f"{side}:g.it_faces_me": it_faces_me,
                f"{side}:g.vote": vote,
                f"{side}:g.dist_bin": _bin(dist, (0.8, 1.3, 2.0, 3.0)),
                f"{side}:g.vote_bin": _bin(vote, _VOTE_BINS),
                f"{side}:g.faces_bin": _bin(faces_it, _COS_BINS) + _bin(it_faces_me, _COS_BINS),
            }
        )
    others = [j for j in range(n) if j != i]
    if others:
        vote_d = np.hypot(*(votes[others] - votes[i]).T)
        dist_d = np.hypot(*(ground[others] - ground[i]).T)
        out["g.min_vote"] = float(vote_d.min())
        out["g.min_dist"] = float(dist_d.min())
        out["g.min_vote_bin"] = _bin(float(vote_d.min()), _VOTE_BINS)
        out["g.min_dist_bin"] = _bin(float(dist_d.min()), (0.8, 1.3, 2.0, 3.0))
        out["g.agreeing_votes"] = float(np.sum((vote_d < 0.7) & (dist_d < 2.5)))
        centre = votes[others].mean(axis=0)
        out["g.vote_to_others"] = float(np.hypot(*(votes[i] - centre)))
        # The frame's o-space estimate: the mean vote of the person whose vote most others
        # agree with, and of those agreeing (one step of GCFF's clustering).
        ospace = _ospace_estimate(ground, votes)
        to_centre = ospace - ground[i]
        reach = float(np.hypot(*to_centre))
        faces = float(facing[i] @ to_centre / max(reach, 1e-6))
        out["g.ospace_vote"] = float(np.hypot(*(votes[i] - ospace)))
        out["g.ospace_dist"] = reach
        out["g.ospace_faces"] = faces
        out["g.ospace_bin"] = _bin(out["g.ospace_vote"], _VOTE_BINS) + _bin(faces, _COS_BINS)
    else:
        out["g.alone"] = 1.0
    return out


def _ospace_estimate(ground: np.ndarray, votes: np.ndarray, radius: float = 0.7) -> np.ndarray:
    """Mean vote of the largest set of agreeing votes (people within 2.5 m of each other)."""
    vote_d = np.hypot(*(votes[:, None, :] - votes[None, :, :]).transpose(2, 0, 1))
    near = np.hypot(*(ground[:, None, :] - ground[None, :, :]).transpose(2, 0, 1)) < 2.5
    agree = (vote_d < radius) & near
    best = int(np.argmax(agree.sum(axis=1) - 1e-3 * vote_d.sum(axis=1)))
    return votes[agree[best]].mean(axis=0)


def sequence_features(
    keypoints: np.ndarray,
    image_size: tuple[int, int],
    feature_set: str = "paper",
    geometry: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[dict[str, Any]]:
    """crfsuite attribute dicts of one left-to-right sequence of poses ``(n, 17, 3)``.

    ``geometry`` (ground positions ``(n, 2)`` and yaws ``(n,)``, robot frame, see
    :func:`perception.features.pose_geometry`) is needed by the geometric feature set.
    """
    if feature_set not in FEATURE_SETS:
        raise ValueError(f"feature_set must be one of {FEATURE_SETS}, got {feature_set!r}")
    if feature_set == "geometric" and geometry is None:
        raise ValueError("the geometric feature set needs each pose's ground position and yaw")
    kp = clean_keypoints(np.asarray(keypoints).reshape(-1, N_KEYPOINTS, 3))
    summaries = [_pose_summary(p, image_size) for p in kp]
    n = len(summaries)
    tokens: list[dict[str, Any]] = []
    for i, me in enumerate(summaries):
        attrs: dict[str, Any] = {"bias": 1.0}
        attrs.update(_own_attributes(me, "", feature_set))
        present: list[tuple[str, int]] = []
        for side, j in (("-1", i - 1), ("+1", i + 1)):
            if 0 <= j < n:
                attrs.update(_own_attributes(summaries[j], f"{side}:", feature_set))
                if feature_set != "paper":
                    attrs.update(_relation(me, summaries[j], side))
                present.append((side, j))
            else:
                attrs["BOS" if side == "-1" else "EOS"] = 1.0
        if feature_set != "paper":
            attrs["n_people"] = float(n)
        if feature_set == "geometric" and geometry is not None:
            attrs.update(_geometric_attributes(geometry[0], geometry[1], i, tuple(present)))
        tokens.append(attrs)
    return tokens


def _check_labels(y: Sequence[Sequence[Any]], lengths: list[int]) -> list[list[str]]:
    if len(y) != len(lengths):
        raise ValueError(f"{len(lengths)} sequences of poses but {len(y)} label sequences")
    out: list[list[str]] = []
    for s, (labels, n) in enumerate(zip(y, lengths, strict=True)):
        seq = [GROUP if lab is True else OUTLIER if lab is False else str(lab) for lab in labels]
        if len(seq) != n:
            raise ValueError(f"sequence {s} has {n} poses but {len(seq)} labels")
        unknown = sorted(set(seq) - set(LABELS))
        if unknown:
            raise ValueError(
                f"sequence {s} has labels {unknown}; use 'G' (group) and 'O' (outlier)"
            )
        out.append(seq)
    return out


class GroupOutlierCRF(BaseEstimator):
    """Left-to-right CRF labelling each person G (in the group) or O (outlier).

    Parameters
    ----------
    feature_set : "paper" or "extended" (module docstring).
    c1, c2 : L1 and L2 regularisation of crfsuite's L-BFGS training.
    max_iterations : L-BFGS iterations.
    all_possible_transitions : learn weights for label bigrams unseen in training too.
    image_size : (width, height) [px] of sequences given as arrays.
    orientation : a fitted OrientationRegressor (in ``sklearn.frozen.FrozenEstimator``), needed
        by the geometric feature set.
    ground : a fitted GroundRegressor (in a ``FrozenEstimator``) for the geometric feature
        set's ground positions; ``None``: the ground-plane estimate.
    mirror : also train on every sequence's mirror image (poses flipped left to right,
        :func:`perception.features.mirror_keypoints`, the labels reversed with them).
    """

    def __init__(
        self,
        feature_set: str = "paper",
        c1: float = 0.1,
        c2: float = 0.1,
        max_iterations: int = 200,
        all_possible_transitions: bool = True,
        image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE,
        orientation: Any = None,
        ground: Any = None,
        mirror: bool = False,
    ) -> None:
        self.feature_set = feature_set
        self.c1 = c1
        self.c2 = c2
        self.max_iterations = max_iterations
        self.all_possible_transitions = all_possible_transitions
        self.image_size = image_size
        self.orientation = orientation
        self.ground = ground
        self.mirror = mirror

    # -- scikit-learn API --------------------------------------------------------------------
    def fit(self, X: Sequence[Sequence_], y: Sequence[Sequence[Any]]) -> GroupOutlierCRF:
        """Train on sequences of poses ``X`` and their label sequences ``y`` ('G' / 'O')."""
        import sklearn_crfsuite  # only when training

        self._check_params()
        feats, lengths = self._featurise(X)
        labels = _check_labels(y, lengths)
        if self.mirror:
            # The mirror image: each frame flipped, its people (and labels) right to left.
            size = (int(self.image_size[0]), int(self.image_size[1]))
            flipped = [
                Group(mirror_keypoints(kp, image_size), image_size)
                for kp, image_size in (_as_sequence(item, size) for item in X)
            ]
            twin_feats, _ = self._featurise(flipped)
            feats = feats + twin_feats
            labels = labels + [seq[::-1] for seq in labels]
        pairs = [(f, lab) for f, lab in zip(feats, labels, strict=True) if f]
        if not pairs:
            raise ValueError("GroupOutlierCRF.fit needs at least one non-empty sequence")
        seen = sorted({lab for _, seq in pairs for lab in seq})
        crf = sklearn_crfsuite.CRF(
            algorithm="lbfgs",
            c1=float(self.c1),
            c2=float(self.c2),
            max_iterations=int(self.max_iterations),
            all_possible_transitions=bool(self.all_possible_transitions),
        )
        crf.fit([f for f, _ in pairs], [lab for _, lab in pairs])
        with open(crf.modelfile.name, "rb") as fh:
            self.model_bytes_ = fh.read()
        crf.modelfile.cleanup()
        self.classes_ = np.array(seen, dtype=object)
        self.n_sequences_ = len(pairs)
        self._tagger_cache = None
        return self

    def predict(self, X: Sequence[Sequence_]) -> list[list[str]]:
        """One label list per sequence, 'G' or 'O' per pose, in the poses' order."""
        check_is_fitted(self, "model_bytes_")
        feats, _ = self._featurise(X)
        tagger = self._tagger()
        return [list(tagger.tag(f)) if f else [] for f in feats]

    def predict_marginals(self, X: Sequence[Sequence_]) -> list[np.ndarray]:
        """Per sequence, the probability that each pose is in the group, shape ``(n,)``."""
        check_is_fitted(self, "model_bytes_")
        feats, _ = self._featurise(X)
        tagger = self._tagger()
        out: list[np.ndarray] = []
        for f in feats:
            if not f:
                out.append(np.zeros(0))
                continue
            tagger.set(f)
            if GROUP in tagger.labels():
                out.append(np.array([tagger.marginal(GROUP, i) for i in range(len(f))]))
            else:
                out.append(np.zeros(len(f)))
        return out

    def score(self, X: Sequence[Sequence_], y: Sequence[Sequence[Any]]) -> float:
        """Macro F1 over the two labels, on every pose of every sequence."""
        y_pred = self.predict(X)
        y_true = _check_labels(y, [len(seq) for seq in y_pred])
        return group_outlier_scores(y_true, y_pred)["macro_f1"]

    # -- internals ---------------------------------------------------------------------------
    def _check_params(self) -> None:
        if self.feature_set not in FEATURE_SETS:
            raise ValueError(f"feature_set must be one of {FEATURE_SETS}, got {self.feature_set!r}")
        if not (self.c1 >= 0 and self.c2 >= 0):
            raise ValueError(f"c1 and c2 must be >= 0, got {self.c1}, {self.c2}")
        if int(self.max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if self.feature_set == "geometric" and self.orientation is None:
            raise ValueError("feature_set='geometric' needs orientation=FrozenEstimator(regressor)")

    def _featurise(self, X: Sequence[Sequence_]) -> tuple[list[list[dict[str, Any]]], list[int]]:
        if isinstance(X, Detections) or (isinstance(X, np.ndarray) and X.ndim == 3):
            raise TypeError("X is a list of sequences; wrap a single sequence in a list")
        size = (int(self.image_size[0]), int(self.image_size[1]))
        seqs = [_as_sequence(item, size) for item in X]
        geometry: list[Any] = [None] * len(seqs)
        if self.feature_set == "geometric":
            geometry = self._geometry(seqs)
        feats: list[list[dict[str, Any]]] = []
        lengths: list[int] = []
        for (kp, image_size), geo in zip(seqs, geometry, strict=True):
            feats.append(
                sequence_features(kp, image_size, self.feature_set, geo) if len(kp) else []
            )
            lengths.append(len(kp))
        return feats, lengths

    def _geometry(self, seqs: list[tuple[np.ndarray, tuple[int, int]]]) -> list[Any]:
        # One regressor call for all poses of all sequences (per image size).
        out: list[Any] = [None] * len(seqs)
        for size in {s for _, s in seqs}:
            idx = [k for k, (kp, s) in enumerate(seqs) if s == size and len(kp)]
            if not idx:
                continue
            allkp = np.concatenate([seqs[k][0] for k in idx])
            ground, yaw = pose_geometry(allkp, size, self.orientation, ground_model=self.ground)
            at = 0
            for k in idx:
                n = len(seqs[k][0])
                out[k] = (ground[at : at + n], yaw[at : at + n])
                at += n
        return out

    def _tagger(self) -> Any:
        import pycrfsuite

        cached = getattr(self, "_tagger_cache", None)
        if cached is None:
            cached = pycrfsuite.Tagger()
            cached.open_inmemory(self.model_bytes_)
            self._tagger_cache = cached
        return cached

    def __getstate__(self) -> dict[str, Any]:
        # The crfsuite tagger is a C object: rebuild it from model_bytes_ after a copy.
        state = self.__dict__.copy()
        state["_tagger_cache"] = None
        return state


def sequence_accuracy(y_true: Sequence[Sequence[str]], y_pred: Sequence[Sequence[str]]) -> float:
    """Fraction of sequences labelled entirely right.

    Computed here because sklearn-crfsuite 0.5.0's ``sequence_accuracy_score`` is wrong when all
    sequences have the same length (numpy turns the lists into a 2D array and compares it
    element-wise).
    """
    if len(y_true) != len(y_pred):
        raise ValueError(f"{len(y_true)} true sequences but {len(y_pred)} predicted")
    if not y_true:
        raise ValueError("sequence_accuracy needs at least one sequence")
    right = sum(list(t) == list(p) for t, p in zip(y_true, y_pred, strict=True))
    return right / len(y_true)


def group_outlier_scores(
    y_true: Sequence[Sequence[str]], y_pred: Sequence[Sequence[str]]
) -> dict[str, float]:
    """Table I of the paper: precision, recall and F1 of G and of O, their (macro) averages.

    ``macro_f1`` is the plain mean of the two classes' F1, as the paper's "Avg." row
    (0.92 and 0.89 -> 0.91); ``weighted_f1`` weights by support; ``sequence_accuracy`` is the
    fraction of frames labelled entirely right.
    """
    flat_true = [lab for seq in y_true for lab in seq]
    flat_pred = [lab for seq in y_pred for lab in seq]
    if len(flat_true) != len(flat_pred):
        raise ValueError("true and predicted label sequences differ in length")
    p, r, f, support = precision_recall_fscore_support(
        flat_true, flat_pred, labels=list(LABELS), zero_division=0
    )
    out: dict[str, float] = {}
    for k, name in enumerate(("group", "outlier")):
        out[f"{name}_precision"] = float(p[k])
        out[f"{name}_recall"] = float(r[k])
        out[f"{name}_f1"] = float(f[k])
        out[f"{name}_support"] = float(support[k])
    out["macro_precision"] = float(np.mean(p))
    out["macro_recall"] = float(np.mean(r))
    out["macro_f1"] = float(np.mean(f))
    out["weighted_f1"] = float(
        f1_score(flat_true, flat_pred, labels=list(LABELS), average="weighted", zero_division=0)
    )
    out["sequence_accuracy"] = sequence_accuracy(y_true, y_pred)
    return out
