"""``fjoin groups-eval``: group detection measured on recorded groups by the standard protocol.

``fjoin groups-eval PATH... [--json]`` reads sequence files in the shared schema (folders are
searched for ``*.json``), groups them by their ``dataset`` field (CoffeeBreak's two sequences
pool into one dataset, each frame weighing the same), runs a detector over each sequence as a
stream and scores it with :mod:`perception.group_metrics` at T = 2/3 and T = 1.

Methods (``--method``): ``affinity`` (default; :class:`perception.groups.GroupTracker` with
learned pair and membership models), ``votes`` (the tracker's facility-location vote model)
and ``gcff`` (a re-implementation of GCFF, Setti et al. 2015, the field's reference).

Honesty: a parameter tuned on a dataset never reports that dataset's frames. ``--protocol``:

* ``cv`` (default; datasets without stored fits fall back to ``default``): blocked two-fold
  cross-validation inside each dataset. Each sequence is cut into its first and second half;
  each fold is reported with what was fitted / tuned on the other fold only (for affinity,
  the two regressions also learn from the *other* datasets, down-weighted, listed as
  ``auxiliary``; the memory, bias and threshold are chosen on the other fold alone). Every
  frame is reported once, so the figures cover the same frames as GCFF's. For ``gcff`` its
  two settings are chosen on the other fold from a grid.
* ``lodo`` (affinity): leave one dataset out, fitted on the other two datasets.
* ``default``: affinity's library model (fitted on all three released datasets, so refused on
  them); the vote model's untuned physical defaults.
* ``released`` (gcff): each sequence's own released GCFF settings, which were chosen on that
  very sequence; in-sample, and flagged so in ``tuned_on``. These give the README's figures.

``--tune cv-first --inner-select NAME`` also chooses dataset NAME's fit settings
(:data:`OPTION_GRID`) by an inner validation on its fitting frames (:func:`select_options`).

``--json`` prints one object: ``{"method", "protocol", "datasets": {NAME: {"T2/3": {"precision",
"recall", "f1"}, "T1": {...}, "n_frames", "tuned_on": [{"reported", "tuned_on", "auxiliary"}],
"gcff", "beats_gcff", "ms_per_frame"}}}``. ``--tune PLAN`` fits instead of reporting and prints
what it found; with ``--write FILE`` it also stores the fits (how
``perception/models/group_affinity.json`` and ``group_votes.json`` were made; see
``docs/groups.md``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from perception.group_metrics import (
    THRESHOLDS,
    ProtocolResult,
    Recording,
    RecordingError,
    evaluate_frames,
    load_recording,
    metres_per_unit,
)
from perception.groups import (
    AFFINITY,
    MEMBER_FEATURE_NAMES,
    VOTES_TUNED,
    AffinityModel,
    GroupParams,
    GroupTracker,
    PersonFollower,
    _affinity_groups,
    member_features,
    orientation_quantum,
    ospace_centers,
    pair_features,
)

# GCFF (each sequence's released settings) on exactly these files, from the data README.
GCFF_REFERENCE: dict[str, dict[str, float]] = {
    "Synth": {"T2/3": 0.97, "T1": 0.91},
    "CoffeeBreak": {"T2/3": 0.88, "T1": 0.63},
    "CocktailParty": {"T2/3": 0.85, "T1": 0.64},
}
# The frames those figures cover: a dataset's sequences and their frame counts. On fewer
# frames (one CoffeeBreak sequence) the reference does not apply.
GCFF_REFERENCE_FRAMES: dict[str, dict[str, int]] = {
    "Synth": {"Synth": 100},
    "CoffeeBreak": {"Seq1": 45, "Seq2": 74},
    "CocktailParty": {"CocktailParty": 320},
}
METHODS: tuple[str, ...] = ("affinity", "votes", "gcff")
PROTOCOLS: tuple[str, ...] = ("cv", "lodo", "default", "released")
FOLDS: tuple[str, ...] = ("first", "second")
TUNE_PLANS: tuple[str, ...] = ("cv-first", "cv-second", "lodo", "all")


@dataclass(frozen=True)
class Split:
    """A contiguous run of one recording's frames, detected as one stream."""

    recording: Recording
    start: int
    stop: int

    @property
    def label(self) -> str:
        return f"{self.recording.dataset}/{self.recording.sequence}[{self.start}:{self.stop}]"

    @property
    def frames(self) -> list[Any]:
        return self.recording.frames[self.start : self.stop]


def find_files(paths: Sequence[str | Path]) -> list[Path]:
    """Sequence files named by ``paths``: files as given, folders searched for ``*.json``."""
    files: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found = sorted(path.rglob("*.json"))
            if not found:
                raise RecordingError(f"{path}: folder holds no *.json sequence file")
            files.extend(found)
        elif path.is_file():
            files.append(path)
        else:
            raise RecordingError(f"{path}: no such file or folder")
    return files


def load_datasets(paths: Sequence[str | Path]) -> dict[str, list[Recording]]:
    """Recordings grouped by dataset name, each dataset's sequences in name order."""
    datasets: dict[str, list[Recording]] = {}
    seen: set[Path] = set()
    for path in find_files(paths):
        if path.resolve() in seen:
            continue
        seen.add(path.resolve())
        rec = load_recording(path)
        datasets.setdefault(rec.dataset, []).append(rec)
    for recs in datasets.values():
        recs.sort(key=lambda r: r.sequence)
    return datasets


def halves(recordings: Sequence[Recording], fold: str) -> list[Split]:
    """The first or second half of every recording's frames (``fold`` in ``FOLDS``)."""
    if fold not in FOLDS:
        raise ValueError(f"fold must be one of {FOLDS}, got {fold!r}")
    out = []
    for rec in recordings:
        mid = rec.n_frames // 2
        out.append(Split(rec, 0, mid) if fold == "first" else Split(rec, mid, rec.n_frames))
    return out


def whole(recordings: Sequence[Recording]) -> list[Split]:
    return [Split(rec, 0, rec.n_frames) for rec in recordings]


# -- detectors behind one interface ----------------------------------------------------------
class FrameDetector(Protocol):
    """Anything that turns a stream of frames into groups of ids."""

    def update(
        self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, ids: np.ndarray
    ) -> list[list[int]]: ...


class TrackerDetector:
    """:class:`GroupTracker` (affinity or votes) as a :class:`FrameDetector`."""

    def __init__(self, tracker: GroupTracker) -> None:
        self.tracker = tracker

    def update(
        self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, ids: np.ndarray
    ) -> list[list[int]]:
        return self.tracker.update(x, y, theta, ids).member_lists(ids)


def gcff_labels(xy: np.ndarray, theta: np.ndarray, stride: float, mdl: float) -> np.ndarray:
    """GCFF's labelling of one frame (Setti et al. 2015, ``gc.m``), in the data's own units.

    Each person votes for ``xy + stride * (cos theta, sin theta)``; a label's centre is the
    mean of its members' votes and costs ``mdl``; a person's cost for a label is the squared
    distance of their vote to its centre plus GCFF's visibility penalty
    ``100 ** (cos * d_k / d_j)`` when, seen from the centre, ``k`` stands behind a nearer ``j``
    (``cos > 0.75``). Labelling and centre re-estimation alternate up to 10 times. GCFF
    solves each labelling by alpha-expansion with label costs; here the same energy (every
    person labelled, ``mdl`` per label) is minimised by the facility-location local search of
    :mod:`perception.groups`. On the released files this reproduces the README's GCFF figures.
    """
    from perception.groups import _facility_location

    n = len(xy)
    votes = xy + stride * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    labels = np.arange(n)
    previous = None
    cost = _gcff_costs(votes, xy, labels, mdl)
    for _ in range(10):
        if previous is not None and np.array_equal(labels, previous):
            break
        previous = labels
        # Everyone must be labelled: an outlier cost far above any label's.
        is_open, _ = _facility_location(cost, np.full(cost.shape[1], mdl), 1e15)
        cols = np.flatnonzero(is_open)
        labels = cols[np.argmin(cost[:, cols], axis=1)]
        labels = np.unique(labels, return_inverse=True)[1]
        cost = _gcff_costs(votes, xy, labels, mdl)
    return labels


def _gcff_costs(votes: np.ndarray, xy: np.ndarray, labels: np.ndarray, mdl: float) -> np.ndarray:
    groups = np.unique(labels)
    cost = np.zeros((len(votes), len(groups)))
    for col, g in enumerate(groups):
        center = votes[labels == g].mean(axis=0)
        cost[:, col] = np.sum((votes - center) ** 2, axis=1)
        near = np.flatnonzero(cost[:, col] < mdl)
        disp = xy[near] - center
        dist = np.maximum(np.hypot(disp[:, 0], disp[:, 1]), 1e-12)
        cos = (disp @ disp.T) / np.outer(dist, dist)  # (j, k)
        behind = (dist[None, :] > dist[:, None]) & (cos > 0.75)
        exponent = np.minimum(cos * dist[None, :] / dist[:, None], 50.0)
        penalty = np.where(behind, np.power(100.0, exponent), 0.0).sum(axis=0)
        cost[near, col] += penalty
    return cost


class GcffDetector:
    """GCFF with fixed settings (data units) as a :class:`FrameDetector`."""

    def __init__(self, stride: float, mdl: float) -> None:
        self.stride, self.mdl = float(stride), float(mdl)

    def update(
        self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, ids: np.ndarray
    ) -> list[list[int]]:
        xy = np.stack([np.asarray(x, float), np.asarray(y, float)], axis=1)
        if len(xy) == 0:
            return []
        labels = gcff_labels(xy, np.asarray(theta, float), self.stride, self.mdl)
        ids = np.asarray(ids)
        return [
            [int(i) for i in ids[labels == g]] for g in np.unique(labels) if np.sum(labels == g) > 1
        ]


# GCFF's settings grid for its own cross-validation, in metres (stride) and m^2 (mdl).
GCFF_STRIDES = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0)  # [m]
GCFF_MDLS = (0.2, 0.4, 0.6, 0.8, 1.2, 1.8, 3.0, 4.5)  # [m^2]

DetectorFactory = Callable[[Recording], FrameDetector]


def tracker_factory(
    method: str,
    params: GroupParams,
    affinity: AffinityModel | None = None,
    scale: float | None = None,
) -> DetectorFactory:
    """A factory making a fresh tracker for each recording (in the recording's units)."""

    def make(rec: Recording) -> FrameDetector:
        unit = scale if scale else metres_per_unit(rec.units)
        return TrackerDetector(GroupTracker(params, unit, method=method, affinity=affinity))

    return make


def gcff_factory(stride_m: float, mdl_m2: float, scale: float | None = None) -> DetectorFactory:
    """GCFF with settings in metres, converted to each recording's units."""

    def make(rec: Recording) -> FrameDetector:
        unit = scale if scale else metres_per_unit(rec.units)
        return GcffDetector(stride_m / unit, mdl_m2 / unit**2)

    return make


def run_splits(
    splits: Sequence[Split], factory: DetectorFactory
) -> tuple[list[Any], list[list[list[int]]], float]:
    """Ground-truth and detected groups (ids) of every frame, and ms per frame detecting."""
    truths, detections = [], []
    elapsed, n = 0.0, 0
    for split in splits:
        detector = factory(split.recording)
        for fr in split.frames:
            t0 = time.perf_counter()
            found = detector.update(fr.xy[:, 0], fr.xy[:, 1], fr.theta, fr.ids)
            elapsed += time.perf_counter() - t0
            n += 1
            truths.append(fr.groups)
            detections.append(found)
    return truths, detections, 1000.0 * elapsed / max(n, 1)


def objective(results: Sequence[dict[str, ProtocolResult]]) -> float:
    """Tuning objective: mean over datasets of the mean F1 at both thresholds."""
    return float(np.mean([np.mean([r.f1 for r in res.values()]) for res in results]))


def score(tuning: dict[str, list[Split]], factory: DetectorFactory) -> float:
    results = []
    for splits in tuning.values():
        truths, detections, _ = run_splits(splits, factory)
        results.append(evaluate_frames(truths, detections))
    return objective(results)


# -- fitting the affinity model --------------------------------------------------------------
AFFINITY_MEMORIES = (0.0, 0.25, 0.5, 0.75)  # logit moving-average weights tried
AFFINITY_BIASES = (-1.0, -0.5, 0.0, 0.5, 1.0)  # logit shifts tried
MEMBER_THRESHOLDS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # membership logits a person must exceed
FACING_MEMORY = 0.5  # smoothed-facing weight: fixed beforehand, not tuned
LOGISTIC_C = 1.0  # inverse L2 strength of the logistic regressions: sklearn's default
AUXILIARY_SHARE = 0.5  # share of the fitting weight the other datasets get in a cv fit


@dataclass(frozen=True)
class FitOptions:
    """Settings of one affinity fit that are not weights (the defaults: the module constants)."""

    auxiliary_share: float = AUXILIARY_SHARE  # share of the fitting weight of other datasets
    logistic_c: float = LOGISTIC_C  # inverse L2 strength of both logistic regressions
    facing_memory: float = FACING_MEMORY  # smoothed-facing weight of the tracker's follower
    quantised_weights: bool = False  # fit weights of their own for quantised-orientation frames
    frame_weighting: bool = False  # every frame weighs the same (else every sample)
    keep_bonuses: tuple[float, ...] = (0.0,)  # tracker hysteresis values tried (0: none)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FitOptions:
        """From the plain dict a stored fit keeps as ``fit_options`` (lists become tuples)."""
        values: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in data.items()
        }
        return cls(**values)


@dataclass
class FrameSample:
    """One frame as the tracker sees it, with its annotation, for fitting."""

    ids: np.ndarray
    xy: np.ndarray  # (n, 2) [m]
    z: np.ndarray  # (n,) the same as complex numbers
    f: np.ndarray  # (n,) unit complex facings
    f_slow: np.ndarray  # (n,) the follower's smoothed facings
    delta: np.ndarray  # (n, n) complex displacements a -> b
    mapping: np.ndarray  # previous frame's index -> this frame's index (-1: gone)
    dead: float  # [rad] half the orientation quantum
    i: np.ndarray
    j: np.ndarray
    features: np.ndarray  # (P, k) pair features
    same: np.ndarray  # (P,) 1 when the pair shares an annotated group
    groups: list[list[int]]  # annotated groups (ids)
    group_mask: np.ndarray  # (G, n) observed members of each annotated group of 2 or more


def frame_samples(
    split: Split, scale: float | None = None, facing_memory: float = FACING_MEMORY
) -> list[FrameSample]:
    """The split's frames as the tracker sees them (same follower, features, units)."""
    unit = scale if scale else metres_per_unit(split.recording.units)
    follower = PersonFollower(facing_memory, GroupParams().match_gate)
    out = []
    for fr in split.frames:
        xy = fr.xy * unit
        mapping, theta_slow = follower.step(xy, fr.theta, fr.ids)
        quantum = orientation_quantum(fr.theta)
        i, j, features = pair_features(xy, fr.theta, quantum, theta_slow)
        group_of = {pid: k for k, grp in enumerate(fr.groups) for pid in grp}
        label = np.array([group_of.get(int(pid), -1) for pid in fr.ids])
        same = (label[i] == label[j]) & (label[i] >= 0)
        masks = [label == k for k in range(len(fr.groups))]
        mask = np.array([m for m in masks if m.sum() >= 2]).reshape(-1, len(fr.ids))
        z = xy[:, 0] + 1j * xy[:, 1]
        out.append(
            FrameSample(
                fr.ids,
                xy,
                z,
                np.exp(1j * fr.theta),
                np.exp(1j * theta_slow),
                z[None, :] - z[:, None],
                mapping,
                quantum / 2.0,
                i,
                j,
                np.ascontiguousarray(features),
                same.astype(int),
                fr.groups,
                mask,
            )
        )
    return out


def smoothed_logits(stream: Sequence[FrameSample], model: AffinityModel, memory: float) -> list:
    """Each frame's pair logits with the tracker's moving average (weight ``memory``)."""
    out, previous = [], None
    for fs in stream:
        w = model.logits(fs.features, fs.dead > 0.0)
        if previous is not None and memory > 0:
            n = len(fs.ids)
            before = np.full((n, n), np.nan)
            prev_k = np.flatnonzero(fs.mapping >= 0)
            cur_k = fs.mapping[prev_k]
            before[np.ix_(cur_k, cur_k)] = previous[np.ix_(prev_k, prev_k)]
            b = before[fs.i, fs.j]
            w = np.where(np.isfinite(b), memory * b + (1.0 - memory) * w, w)
        n = len(fs.ids)
        previous = np.full((n, n), np.nan)
        previous[fs.i, fs.j] = w
        previous[fs.j, fs.i] = w
        out.append(w)
    return out


def stream_groups(
    stream: Sequence[FrameSample],
    model: AffinityModel,
    memory: float,
    bias: float,
    threshold: float,
    logits: list | None = None,
    keep: float = 0.0,
) -> list[list[list[int]]]:
    """Detected groups (ids) of every frame of a stream, exactly as the tracker finds them
    (``keep``: the tracker's hysteresis, :attr:`AffinityModel.keep_bonus`)."""
    logits = logits if logits is not None else smoothed_logits(stream, model, memory)
    out: list[list[list[int]]] = []
    before = np.zeros((0, 0), dtype=bool)  # previous frame: who shared a detected group
    for fs, w in zip(stream, logits):
        n = len(fs.ids)
        together = np.zeros((n, n), dtype=bool)
        if keep > 0:
            prev_k = np.flatnonzero(fs.mapping >= 0)
            cur_k = fs.mapping[prev_k]
            together[np.ix_(cur_k, cur_k)] = before[np.ix_(prev_k, prev_k)]
        if n < 2:
            out.append([])
            before = together
            continue
        grouping = w + keep * together[fs.i, fs.j] if keep > 0 else w
        mask, _, _ = _affinity_groups(
            fs.z, fs.f, fs.f_slow, fs.dead, fs.delta, grouping, model, bias, threshold
        )
        out.append([[int(fs.ids[k]) for k in np.flatnonzero(row)] for row in mask])
        if keep > 0:
            before = np.zeros((n, n), dtype=bool)
            for row in mask:
                before[np.ix_(row, row)] = True
            np.fill_diagonal(before, False)
    return out


def _member_samples(
    stream: Sequence[FrameSample], model: AffinityModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Membership features of everyone for every annotated group (its o-space centre as the
    recorded scenes place it), labels (1: a member), whether the sample's frame has
    quantised orientations and how many samples its frame gave."""
    features, labels, quantised, per_frame = [], [], [], []
    for fs in stream:
        if len(fs.group_mask) == 0:
            continue
        n = len(fs.ids)
        w = np.zeros((n, n))
        w[fs.i, fs.j] = w[fs.j, fs.i] = model.logits(fs.features, fs.dead > 0.0)
        xy_facing = np.stack([fs.f.real, fs.f.imag], axis=1)
        slow_facing = np.stack([fs.f_slow.real, fs.f_slow.imag], axis=1)
        centers, _ = ospace_centers(fs.xy, xy_facing, fs.group_mask)
        f = member_features(fs.xy, xy_facing, slow_facing, fs.dead, centers, fs.group_mask, w)
        features.append(f.reshape(-1, f.shape[-1]))
        labels.append(fs.group_mask.reshape(-1))
        quantised.append(np.full(fs.group_mask.size, fs.dead > 0.0))
        per_frame.append(np.full(fs.group_mask.size, float(fs.group_mask.size)))
    if not features:
        empty = np.zeros(0)
        return np.zeros((0, len(MEMBER_FEATURE_NAMES))), empty, empty.astype(bool), empty
    return (
        np.concatenate(features),
        np.concatenate(labels).astype(int),
        np.concatenate(quantised),
        np.concatenate(per_frame),
    )


def _weighted_logistic(
    parts: Sequence[tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]],
    c: float = LOGISTIC_C,
    quantised_weights: bool = False,
) -> Logistic:
    """Standardised L2 logistic regression on several parts, each ``(X, y, total_weight,
    quantised, relative)``: a part's samples share its total weight in proportion to
    ``relative`` (all ones: evenly); ``quantised`` flags the samples from frames with
    quantised orientations.

    With ``quantised_weights`` (and quantised samples present) the design gets a second
    block, the standardised features times the flag, and the flag itself: their
    coefficients are what quantised frames add to the shared weights, under the same L2
    penalty, so they stay near zero unless the quantised samples disagree with the rest."""
    from sklearn.linear_model import LogisticRegression

    parts = [p for p in parts if len(p[1])]
    x = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    flags = np.concatenate([p[3] for p in parts]).astype(float)[:, None]
    if y.min() == y.max():
        raise ValueError("the fitting frames need samples both inside and outside groups")
    weight = np.concatenate([p[2] * p[4] / p[4].sum() for p in parts])
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    design = (x - mean) / scale
    k = x.shape[1]
    own = quantised_weights and bool(flags.any())
    if own:
        design = np.concatenate([design, design * flags, flags], axis=1)
    lr = LogisticRegression(C=c, max_iter=5000)
    lr.fit(design, y, sample_weight=weight)
    coef = lr.coef_[0]
    if not own:
        return Logistic(mean, scale, coef, float(lr.intercept_[0]))
    return Logistic(
        mean, scale, coef[:k], float(lr.intercept_[0]), coef[k : 2 * k], float(coef[2 * k])
    )


@dataclass(frozen=True)
class Logistic:
    """A fitted standardised logistic regression (see :func:`_weighted_logistic`)."""

    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    quantised_coef: np.ndarray | None = None  # added to coef on quantised frames
    quantised_intercept: float = 0.0


def _part_weights(
    counts: dict[str, int], tuning: Sequence[str], share: float = AUXILIARY_SHARE
) -> dict[str, float]:
    """Total fitting weight per dataset from its sample count: every tuning dataset the same
    (the mean of their counts, so a sample weighs about 1), the other (auxiliary) datasets
    together ``share`` of the whole, split evenly between them."""
    unit = float(np.mean([counts[k] for k in tuning]))
    weights = {k: unit for k in tuning}
    auxiliary = [k for k in counts if k not in tuning]
    if auxiliary:
        total = unit * len(tuning) * share / (1.0 - share)
        weights.update({k: total / len(auxiliary) for k in auxiliary})
    return weights


def fit_affinity(
    tuning: dict[str, list[Split]],
    auxiliary: dict[str, list[Split]] | None = None,
    log: Any = None,
    options: FitOptions = FitOptions(),
) -> tuple[AffinityModel, float]:
    """Fit the affinity model on ``tuning``'s frames (helped by ``auxiliary`` datasets), then
    choose memory, bias and membership threshold on ``tuning``'s frames.

    The pair model is a standardised L2 logistic regression (``C = LOGISTIC_C``) on every pair
    of every frame; each tuning dataset weighs the same and the auxiliary datasets together
    ``AUXILIARY_SHARE`` of the whole. The membership model is fitted the same way on everyone's
    features for each annotated group (its centre placed as for the recorded scenes, the pair
    logits from the pair model). Then the tracker's memory, the bias and the membership
    threshold are chosen from a 4 x 5 x 5 grid by the tuning objective (mean F1 at both
    thresholds, averaged over the tuning datasets) on the tuning frames only. ``options``
    sets the auxiliary share, the L2 strength, the facing memory, weights of their own for
    quantised frames and frame weighting (:class:`FitOptions`; :func:`select_options`
    chooses them by inner validation).
    """
    auxiliary = auxiliary or {}
    streams = {
        name: [frame_samples(s, facing_memory=options.facing_memory) for s in splits]
        for name, splits in {**tuning, **auxiliary}.items()
    }

    def frames_of(name: str) -> list[FrameSample]:
        return [fs for stream in streams[name] for fs in stream]

    pair_x = {k: np.concatenate([fs.features for fs in frames_of(k)]) for k in streams}
    pair_y = {k: np.concatenate([fs.same for fs in frames_of(k)]) for k in streams}
    pair_q = {
        k: np.concatenate([np.full(len(fs.same), fs.dead > 0.0) for fs in frames_of(k)])
        for k in streams
    }
    # Relative sample weights: the protocol averages precision and recall over frames, so
    # with frame_weighting a frame's pairs share one unit (a crowded frame's many pairs
    # would otherwise outweigh a sparse frame, e.g. CoffeeBreak Seq2 over Seq1).
    pair_rel = {
        k: np.concatenate(
            [
                np.full(
                    len(fs.same), 1.0 / max(len(fs.same), 1) if options.frame_weighting else 1.0
                )
                for fs in frames_of(k)
            ]
        )
        for k in streams
    }
    share, c = options.auxiliary_share, options.logistic_c
    weights = _part_weights({k: len(v) for k, v in pair_y.items()}, list(tuning), share)
    own = options.quantised_weights
    pair = _weighted_logistic(
        [(pair_x[k], pair_y[k], weights[k], pair_q[k], pair_rel[k]) for k in streams], c, own
    )
    n_member = len(MEMBER_FEATURE_NAMES)
    # The membership samples need pair logits only: a membership model of zeros stands in.
    unused = Logistic(np.zeros(n_member), np.ones(n_member), np.zeros(n_member), 0.0)
    labels = tuple(s.label for splits in tuning.values() for s in splits)
    pair_only = _model(pair, unused, labels, options.facing_memory)
    member_parts = {k: _member_samples(frames_of(k), pair_only) for k in streams}
    weights = _part_weights({k: len(v[1]) for k, v in member_parts.items()}, list(tuning), share)
    member = _weighted_logistic(
        [
            (x, y, weights[k], q, 1.0 / per_frame if options.frame_weighting else per_frame**0)
            for k, (x, y, q, per_frame) in member_parts.items()
        ],
        c,
        own,
    )
    base = _model(pair, member, labels, options.facing_memory)
    best, best_model = -math.inf, base
    for memory in AFFINITY_MEMORIES:
        logits = {k: [smoothed_logits(s, base, memory) for s in streams[k]] for k in tuning}
        grid = itertools.product(options.keep_bonuses, AFFINITY_BIASES, MEMBER_THRESHOLDS)
        for keep, bias, threshold in grid:
            results = []
            for k in tuning:
                truths, found = [], []
                for stream, w in zip(streams[k], logits[k]):
                    truths += [fs.groups for fs in stream]
                    found += stream_groups(stream, base, memory, bias, threshold, w, keep)
                results.append(evaluate_frames(truths, found))
            value = objective(results)
            if value > best + 1e-9:
                best = value
                best_model = replace(
                    base, memory=memory, bias=bias, member_threshold=threshold, keep_bonus=keep
                )
                if log:
                    print(
                        f"memory {memory} keep {keep} bias {bias} threshold {threshold}: "
                        f"{best:.4f}",
                        file=log,
                        flush=True,
                    )
    return best_model, best


# Fit settings an inner validation chooses among (``--inner-select``): the module's defaults
# first, so that a tie keeps them. Fixed before the selection's reported figures were
# computed (docs/groups.md says what was looked at before).
OPTION_GRID: tuple[FitOptions, ...] = tuple(
    FitOptions(share, c, FACING_MEMORY, own, per_frame)
    for per_frame in (False, True)
    for own in (False, True)
    for c in (LOGISTIC_C, 0.1)
    for share in (AUXILIARY_SHARE, 0.25, 0.75)
)


def inner_halves(splits: Sequence[Split], part: str) -> list[Split]:
    """The first or second half of every split (``part`` in ``FOLDS``): the inner folds."""
    if part not in FOLDS:
        raise ValueError(f"part must be one of {FOLDS}, got {part!r}")
    out = []
    for s in splits:
        mid = s.start + (s.stop - s.start) // 2
        out.append(
            Split(s.recording, s.start, mid) if part == "first" else Split(s.recording, mid, s.stop)
        )
    return out


def inner_validation(
    tuning: dict[str, list[Split]],
    auxiliary: dict[str, list[Split]] | None,
    options: FitOptions,
) -> float:
    """How well ``options`` fit, judged on the fitting frames alone: each tuning split is cut
    into halves, a model fitted (``fit_affinity``, the same auxiliary data) on one half
    reports the other, both ways; the objective of the pooled reports. Nothing outside
    ``tuning`` and ``auxiliary`` is read."""
    results = []
    for name, splits in tuning.items():
        truths: list[Any] = []
        found: list[Any] = []
        for fit_part, report_part in zip(FOLDS, reversed(FOLDS)):
            model, _ = fit_affinity(
                {name: inner_halves(splits, fit_part)}, auxiliary, None, options
            )
            factory = tracker_factory("affinity", GroupParams(), model)
            t, d, _ = run_splits(inner_halves(splits, report_part), factory)
            truths += t
            found += d
        results.append(evaluate_frames(truths, found))
    return objective(results)


def select_options(
    tuning: dict[str, list[Split]],
    auxiliary: dict[str, list[Split]] | None,
    grid: Sequence[FitOptions] = OPTION_GRID,
    log: Any = None,
) -> tuple[FitOptions, float]:
    """The fit settings of ``grid`` with the best :func:`inner_validation` (the first of
    equals), and that value."""
    best, chosen = -math.inf, grid[0]
    for options in grid:
        value = inner_validation(tuning, auxiliary, options)
        if log:
            print(f"inner validation {options}: {value:.4f}", file=log, flush=True)
        if value > best + 1e-9:
            best, chosen = value, options
    return chosen, best


def _model(
    pair: Logistic,
    member: Logistic,
    tuned_on: tuple[str, ...],
    facing_memory: float = FACING_MEMORY,
) -> AffinityModel:
    def floats(v: np.ndarray | None) -> tuple[float, ...]:
        return () if v is None else tuple(float(x) for x in v)

    return AffinityModel(
        mean=floats(pair.mean),
        scale=floats(pair.scale),
        coef=floats(pair.coef),
        intercept=pair.intercept,
        member_mean=floats(member.mean),
        member_scale=floats(member.scale),
        member_coef=floats(member.coef),
        member_intercept=member.intercept,
        facing_memory=facing_memory,
        tuned_on=tuned_on,
        quantised_coef=floats(pair.quantised_coef),
        quantised_intercept=pair.quantised_intercept,
        member_quantised_coef=floats(member.quantised_coef),
        member_quantised_intercept=member.quantised_intercept,
    )


# -- tuning the vote model -------------------------------------------------------------------
# The vote model's search space: name -> (low, high, scale, chance of None). Sigmas are searched
# on a log scale; an optional term is switched off with the given chance.
SEARCH_SPACE: dict[str, tuple[float, float, str, float]] = {
    "stride_min": (0.05, 0.6, "lin", 0.0),
    "stride_max": (0.5, 1.6, "lin", 0.0),
    "radial_sigma": (0.05, 0.6, "log", 0.0),
    "angle_sigma": (0.2, 4.0, "log", 0.0),
    "angle_tolerance": (0.0, 0.8, "lin", 0.0),
    "ring_sigma": (0.05, 1.0, "log", 0.4),
    "vote_sigma": (0.05, 1.0, "log", 0.4),
    "gaze_cost": (0.0, 1.0, "lin", 0.4),
    "group_cost": (0.0, 2.0, "lin", 0.0),
    "block_radius": (0.05, 0.4, "lin", 0.0),
    "block_ratio": (1.2, 3.0, "lin", 0.5),
    "facing_memory": (0.0, 0.9, "lin", 0.0),
    "keep_discount": (0.0, 1.0, "lin", 0.0),
    "stick_bonus": (0.0, 1.0, "lin", 0.0),
}
# Where the vote tuner starts: the physical guesses of GroupParams' defaults (not tuned).
INITIAL_GUESS: dict[str, Any] = {
    k: v for k, v in asdict(GroupParams()).items() if k in SEARCH_SPACE
}


def _to_unit(name: str, value: float) -> float:
    lo, hi, scale, _ = SEARCH_SPACE[name]
    if scale == "log":
        return (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return (value - lo) / (hi - lo)


def _from_unit(name: str, u: float) -> float:
    lo, hi, scale, _ = SEARCH_SPACE[name]
    u = min(max(u, 0.0), 1.0)
    if scale == "log":
        return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
    return float(lo + u * (hi - lo))


def _valid(kw: dict[str, Any]) -> bool:
    return kw["stride_min"] < kw["stride_max"] - 0.1


def _sample(rng: np.random.Generator) -> dict[str, Any]:
    while True:
        kw: dict[str, Any] = {}
        for name, (_, _, _, p_none) in SEARCH_SPACE.items():
            value = _from_unit(name, float(rng.random()))
            kw[name] = None if p_none and rng.random() < p_none else value
        if _valid(kw):
            return kw


def _perturb(kw: dict[str, Any], rng: np.random.Generator, step: float) -> dict[str, Any]:
    while True:
        out: dict[str, Any] = {}
        for name, (_, _, _, p_none) in SEARCH_SPACE.items():
            value = kw[name]
            if p_none and rng.random() < 0.1:  # switch an optional term on or off
                value = _from_unit(name, float(rng.random())) if value is None else None
            elif value is not None:
                value = _from_unit(name, _to_unit(name, value) + step * float(rng.normal()))
            out[name] = value
        if _valid(out):
            return out


def tune_votes(
    tuning: dict[str, list[Split]],
    rng: np.random.Generator,
    n_random: int = 80,
    n_local: int = 80,
    log: Any = None,
) -> tuple[GroupParams, float]:
    """Random search from ``INITIAL_GUESS``, then a local random walk around the best.

    The walk perturbs every setting at once (Gaussian steps in the search space's unit cube,
    shrinking from 0.15 to 0.03) and keeps a step only when the objective improves.
    Deterministic for a given ``rng``. Returns the best parameters and their objective.
    """

    def value_of(kw: dict[str, Any]) -> float:
        return score(tuning, tracker_factory("votes", GroupParams(**kw)))

    best_kw = dict(INITIAL_GUESS)
    best = value_of(best_kw)
    for it in range(n_random):
        kw = _sample(rng)
        value = value_of(kw)
        if value > best:
            best, best_kw = value, kw
            if log:
                print(f"random {it}: {best:.4f}", file=log, flush=True)
    for it in range(n_local):
        step = 0.15 - 0.12 * it / max(n_local - 1, 1)
        kw = _perturb(best_kw, rng, step)
        value = value_of(kw)
        if value > best + 1e-6:
            best, best_kw = value, kw
            if log:
                print(f"local {it}: {best:.4f}", file=log, flush=True)
    return GroupParams(**best_kw), best


def tune_gcff(tuning: dict[str, list[Split]]) -> tuple[tuple[float, float], float]:
    """GCFF's stride [m] and mdl [m^2] chosen from the grid by the tuning objective."""
    best, best_setting = -math.inf, (GCFF_STRIDES[0], GCFF_MDLS[0])
    for setting in itertools.product(GCFF_STRIDES, GCFF_MDLS):
        value = score(tuning, gcff_factory(*setting))
        if value > best + 1e-9:
            best, best_setting = value, setting
    return best_setting, best


def tuning_sets(
    datasets: dict[str, list[Recording]], plan: str
) -> dict[str, dict[str, list[Split]]]:
    """What each tuning run of ``plan`` sees, keyed by the entry it produces.

    ``cv-first`` / ``cv-second``: per dataset, the first (second) half of each of its
    sequences; those fits report the other halves. ``lodo``: per dataset, the other datasets
    whole. ``all``: everything whole (the library default).
    """
    if plan == "all":
        return {"default": {name: whole(recs) for name, recs in datasets.items()}}
    runs: dict[str, dict[str, list[Split]]] = {}
    for name, recs in datasets.items():
        if plan == "lodo":
            others = {k: whole(v) for k, v in datasets.items() if k != name}
            if not others:
                raise ValueError("lodo tuning needs at least two datasets")
            runs[name] = others
        elif plan in ("cv-first", "cv-second"):
            runs[name] = {name: halves(recs, plan.split("-")[1])}
        else:
            raise ValueError(f"unknown tuning plan {plan!r}; known: {', '.join(TUNE_PLANS)}")
    return runs


def auxiliary_sets(
    datasets: dict[str, list[Recording]], plan: str
) -> dict[str, dict[str, list[Split]]]:
    """The other datasets an affinity fit of ``plan`` may learn from besides its tuning
    frames, keyed like :func:`tuning_sets`: for ``cv-*`` each dataset's fit also sees the
    other datasets whole (never its own reported half); ``lodo`` and ``all`` use none."""
    if plan in ("cv-first", "cv-second"):
        return {name: {k: whole(v) for k, v in datasets.items() if k != name} for name in datasets}
    return {key: {} for key in tuning_sets(datasets, plan)}


# -- reporting -------------------------------------------------------------------------------
Plan = tuple[list[Split], DetectorFactory, Any]


def _plans(
    name: str,
    recordings: list[Recording],
    method: str,
    protocol: str,
    overrides: dict[str, Any],
    scale: float | None,
) -> list[Plan]:
    """Which frames are reported with which detector, and what that detector was tuned on."""
    params = GroupParams().with_updates(**overrides) if overrides else GroupParams()
    if method == "gcff":
        if protocol == "released":
            plans: list[Plan] = []
            for rec in recordings:
                stride, mdl = rec.params.get("stride"), rec.params.get("mdl")
                if stride is None or mdl is None:
                    raise ValueError(f"{rec.path}: no released GCFF stride / mdl in its params")
                unit = scale if scale else metres_per_unit(rec.units)
                factory = gcff_factory(stride * unit, mdl * unit**2, scale)
                split = whole([rec])
                plans.append((split, factory, [s.label for s in split] + ["(in-sample)"]))
            return plans
        if protocol == "cv":
            plans = []
            for fold, other in zip(FOLDS, reversed(FOLDS)):
                train = halves(recordings, other)
                setting, _ = tune_gcff({name: train})
                plans.append(
                    (
                        halves(recordings, fold),
                        gcff_factory(*setting, scale),
                        [s.label for s in train],
                    )
                )
            return plans
        raise ValueError("gcff reports with --protocol released or cv")
    if overrides and method == "votes":
        return [(whole(recordings), tracker_factory("votes", params, None, scale), "user")]
    if method == "votes":
        if protocol == "default" or (protocol == "cv" and name not in VOTES_TUNED["cv"]):
            untuned = "nothing (physical defaults)"
            return [(whole(recordings), tracker_factory("votes", params, None, scale), untuned)]
        if protocol != "cv":
            raise ValueError("the vote model reports with --protocol cv or default")
        table = VOTES_TUNED["cv"]
        plans = []
        for fold, other in zip(FOLDS, reversed(FOLDS)):
            entry = table[name][other]
            tuned = GroupParams(**entry["params"])
            plans.append(
                (
                    halves(recordings, fold),
                    tracker_factory("votes", tuned, None, scale),
                    entry["tuned_on"],
                )
            )
        return plans
    # affinity; a dataset without stored cross-validation fits is reported with the default
    # model, which never saw it.
    if protocol == "cv" and name not in AFFINITY["cv"]:
        protocol = "default"
    if protocol == "cv":
        plans = []
        for fold, other in zip(FOLDS, reversed(FOLDS)):
            model = AffinityModel.from_dict(AFFINITY["cv"][name][other])
            factory = tracker_factory("affinity", params, model, scale)
            plans.append((halves(recordings, fold), factory, _provenance(model)))
        return plans
    if protocol == "lodo":
        if name not in AFFINITY["lodo"]:
            raise ValueError(f"no leave-one-out affinity model for dataset {name!r}")
        model = AffinityModel.from_dict(AFFINITY["lodo"][name])
        factory = tracker_factory("affinity", params, model, scale)
        return [(whole(recordings), factory, _provenance(model))]
    if protocol == "default":
        model = AffinityModel.from_dict(AFFINITY["default"])
        if name in {label.split("/")[0] for label in model.tuned_on}:
            raise ValueError(
                f"the default affinity model was fitted on {name}; report it with --protocol "
                "cv or lodo"
            )
        factory = tracker_factory("affinity", params, model, scale)
        return [(whole(recordings), factory, list(model.tuned_on))]
    raise ValueError("the affinity method reports with --protocol cv, lodo or default")


def _provenance(model: AffinityModel) -> dict[str, list[str]]:
    """What an affinity model saw: ``tuned_on`` (its own dataset's frames: both regressions
    and the memory / bias / threshold choice) and ``auxiliary`` (other datasets that helped
    the regressions only)."""
    return {"tuned_on": list(model.tuned_on), "auxiliary": list(model.auxiliary)}


def report_dataset(
    name: str,
    recordings: list[Recording],
    method: str = "affinity",
    protocol: str = "cv",
    overrides: dict[str, Any] | None = None,
    scale: float | None = None,
) -> dict[str, Any]:
    """Figures for one dataset: the protocol at both thresholds, provenance and speed."""
    plans = _plans(name, recordings, method, protocol, overrides or {}, scale)
    truths: list[Any] = []
    detections: list[Any] = []
    folds = []
    total_ms = 0.0
    for splits, factory, tuned_on in plans:
        t, d, ms = run_splits(splits, factory)
        truths += t
        detections += d
        total_ms += ms * len(t)
        fold = {"reported": [s.label for s in splits], "tuned_on": tuned_on}
        if isinstance(tuned_on, dict):  # affinity: the tuning frames and the other datasets
            fold = {"reported": fold["reported"], **tuned_on}
        folds.append(fold)
    results = evaluate_frames(truths, detections)
    out: dict[str, Any] = {k: v.as_dict() for k, v in results.items()}
    out["n_frames"] = len(truths)
    out["sequences"] = [r.sequence for r in recordings]
    out["tuned_on"] = folds
    out["ms_per_frame"] = total_ms / max(len(truths), 1)
    if name in GCFF_REFERENCE:
        covered = {r.sequence: len(r.frames) for r in recordings}
        if covered == GCFF_REFERENCE_FRAMES[name]:
            out["gcff"] = GCFF_REFERENCE[name]
            out["beats_gcff"] = all(out[t]["f1"] > GCFF_REFERENCE[name][t] for t in THRESHOLDS)
        else:
            sequences = ", ".join(GCFF_REFERENCE_FRAMES[name])
            out["gcff_note"] = (
                f"GCFF's reference covers {name} {sequences} whole; on these frames compare "
                "with --method gcff --protocol released"
            )
    return out


def _parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    known = set(asdict(GroupParams()))
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--param takes NAME=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        if key not in known:
            raise ValueError(f"unknown detector setting {key!r}; known: {', '.join(sorted(known))}")
        if value.lower() in ("none", "null"):
            out[key] = None
        elif key == "orientation_quantum" and value == "auto":
            out[key] = value
        else:
            try:
                out[key] = int(value) if key.startswith(("n_", "max_")) else float(value)
            except ValueError:
                raise ValueError(f"--param {key} needs a number, got {value!r}") from None
    GroupParams(**out)  # validates the values
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="PATH", help="sequence files or folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--method", choices=METHODS, default="affinity", help="detector")
    parser.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default=None,
        help="which tuned settings report each dataset (default: cv; gcff: released)",
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a GroupParams setting (repeatable; votes figures are then tuned_on "
        "'user'; for affinity it shapes the o-space centre fit only)",
    )
    parser.add_argument(
        "--metres-per-unit",
        type=float,
        default=None,
        help="data unit in metres (default: read from each file's units, e.g. cm -> 0.01)",
    )
    parser.add_argument(
        "--tune",
        choices=TUNE_PLANS,
        default=None,
        help="fit / tune instead of reporting and print the result (see tuning_sets)",
    )
    parser.add_argument("--seed", type=int, default=0, help="vote tuner seed")
    parser.add_argument(
        "--budget", type=int, default=80, help="vote tuner: this many random samples, as many local"
    )
    parser.add_argument(
        "--inner-select",
        action="append",
        default=[],
        metavar="DATASET",
        help="with --tune cv-*: choose this dataset's fit settings (auxiliary share, L2 "
        "strength, weights of its own for quantised orientations, frame weighting) by an "
        "inner validation on its fitting frames (repeatable)",
    )
    parser.add_argument(
        "--write",
        type=Path,
        default=None,
        metavar="JSON",
        help="with --tune: also store the fits in this file, in the layout of "
        "perception/models/group_affinity.json or group_votes.json (cv/NAME/FOLD, lodo/NAME, "
        "default), keeping its other entries",
    )


def _tune_command(args: argparse.Namespace, datasets: dict[str, list[Recording]]) -> int:
    out: dict[str, Any] = {}
    auxiliary = auxiliary_sets(datasets, args.tune)
    for key, tuning in tuning_sets(datasets, args.tune).items():
        print(f"fitting {key} ({args.method}, {args.tune})", file=sys.stderr, flush=True)
        labels = [s.label for splits in tuning.values() for s in splits]
        if args.method == "affinity":
            extra: dict[str, Any] = {}
            options = FitOptions()
            if key in args.inner_select:
                if not args.tune.startswith("cv-"):
                    raise ValueError("--inner-select works with --tune cv-first or cv-second")
                options, inner = select_options(tuning, auxiliary[key], log=sys.stderr)
                extra = {"fit_options": asdict(options), "inner_validation": inner}
            model, value = fit_affinity(tuning, auxiliary[key], sys.stderr, options)
            helped = [s.label for splits in auxiliary[key].values() for s in splits]
            model = replace(model, auxiliary=tuple(helped))
            out[key] = {**model.as_dict(), "tuned_on": labels, "objective": value, **extra}
        elif args.method == "votes":
            rng = np.random.default_rng(args.seed)
            params, value = tune_votes(tuning, rng, args.budget, args.budget, log=sys.stderr)
            chosen = {k: v for k, v in asdict(params).items() if k in SEARCH_SPACE}
            out[key] = {"tuned_on": labels, "objective": value, "params": chosen}
        else:
            setting, value = tune_gcff(tuning)
            out[key] = {
                "tuned_on": labels,
                "objective": value,
                "stride_m": setting[0],
                "mdl_m2": setting[1],
            }
    if args.write is not None:
        store_fits(args.write, args.tune, out)
    print(json.dumps(out, indent=None if args.json else 2))
    return 0


def store_fits(path: Path, plan: str, fits: dict[str, Any]) -> None:
    """Merge the fits of one tuning plan into a stored settings file (created if missing):
    ``cv-first`` / ``cv-second`` under ``cv/NAME/first|second``, ``lodo`` under
    ``lodo/NAME``, ``all`` as ``default``. Other entries are kept."""
    stored: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    if plan in ("cv-first", "cv-second"):
        fold = plan.split("-")[1]
        for name, entry in fits.items():
            stored.setdefault("cv", {}).setdefault(name, {})[fold] = entry
    elif plan == "lodo":
        stored.setdefault("lodo", {}).update(fits)
    else:
        stored["default"] = fits["default"]
    path.write_text(json.dumps(stored, indent=1) + "\n")


def _table(report: dict[str, Any]) -> str:
    lines = [
        f"method {report['method']}, protocol {report['protocol']}",
        f"{'dataset':<14} {'frames':>6} {'T':>4} {'P':>6} {'R':>6} {'F1':>6} {'GCFF':>6}",
    ]
    for name, res in report["datasets"].items():
        for t in THRESHOLDS:
            ref = res.get("gcff", {}).get(t)
            ref_text = f"{ref:6.2f}" if ref is not None else f"{'-':>6}"
            lines.append(
                f"{name:<14} {res['n_frames']:>6} {t[1:]:>4} {res[t]['precision']:6.3f} "
                f"{res[t]['recall']:6.3f} {res[t]['f1']:6.3f} {ref_text}"
            )
        for fold in res["tuned_on"]:
            tuned = fold["tuned_on"]
            if fold.get("auxiliary"):
                tuned = list(tuned) + [f"(helped by {', '.join(fold['auxiliary'])})"]
            tuned_text = tuned if isinstance(tuned, str) else ", ".join(tuned)
            lines.append(
                f"{'':<14} reported {', '.join(fold['reported'])} <- tuned on {tuned_text}"
            )
        if "gcff_note" in res:
            lines.append(f"{'':<14} {res['gcff_note']}")
        lines.append(f"{'':<14} detector {res['ms_per_frame']:.2f} ms per frame")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        datasets = load_datasets(args.paths)
        overrides = _parse_overrides(args.param)
        if args.metres_per_unit is not None and not args.metres_per_unit > 0:
            raise ValueError("--metres-per-unit must be > 0")
        if args.tune:
            return _tune_command(args, datasets)
        protocol = args.protocol or ("released" if args.method == "gcff" else "cv")
        report = {
            "method": args.method,
            "protocol": "user" if overrides and args.method == "votes" else protocol,
            "thresholds": dict(THRESHOLDS),
            "datasets": {
                name: report_dataset(
                    name, recs, args.method, protocol, overrides, args.metres_per_unit
                )
                for name, recs in datasets.items()
            },
        }
    except (RecordingError, ValueError) as err:
        print(f"fjoin groups-eval: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        print(_table(report))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="fjoin groups-eval", description="evaluate group detection on recorded groups"
    )
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
