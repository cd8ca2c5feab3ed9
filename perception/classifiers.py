"""The paper's SVM classifiers: F-formation, approach angle, and both jointly.

Each is an RBF-kernel ``SVC`` in a ``Pipeline(PoseFeatures, StandardScaler, SVC)`` whose ``C``
and ``gamma`` are chosen by ``GridSearchCV`` (stratified folds, weighted F1) on the data given
to ``fit`` - the training split only; the test split never reaches ``fit``.

* :func:`formation_classifier`: the four paper formations from the group members' poses.
* :func:`angle_classifier`: the viewing-angle bin (-90 .. 90) from the members' poses with the
  group's formation appended as a one-hot (the paper: "we use the output of the F-formation
  classifier as an additional feature and also filter it based on the set of people who belong
  to the same group"); train it on true formations, predict with the formation classifier's
  output (:func:`perception.features.with_formations`).
* :func:`joint_classifier`: formation and angle as one label ``"L-shaped/-30"``
  (:func:`joint_label`); the classes are whatever occurs in the training data, 27 for the paper's
  grid because face-to-face's +90 view folds onto -90.

Prediction: ``predict`` does not go through scikit-learn's ``Pipeline.predict`` (input
validation and libsvm's call overhead cost about half a millisecond for one group, over the
Perceiver's budget) but through :class:`CompiledRBF`: the fitted scaler, the RBF kernel against
the support vectors and libsvm's one-vs-one vote, in numpy, from the SVC's own ``dual_coef_``
and ``intercept_``. It gives the SVC's classes (tests compare it with ``SVC.predict``); it is
built on first use and never saved (model files hold the scikit-learn objects only).

Probabilities: ``SVC(probability=...)`` is deprecated in scikit-learn 1.9, so with
``calibrate=True`` the tuned pipeline is wrapped in ``CalibratedClassifierCV`` (sigmoid,
``ensemble=False``: calibrators fitted on cross-validated decision values, one final SVC), and
``predict_proba`` reads it. ``predict`` is the SVC's own decision in both cases.

Mirror images (``mirror="formation" | "angle" | "joint"``): every training group also enters
flipped left to right (:func:`perception.features.mirror_group`), with the label its mirror
image has (:func:`mirror_label`). The cross-validation folds keep each group and its twin
together, so no fold is scored on a twin of what it trained on.

``gamma_grid`` is given in multiples of ``1 / n_features`` (scikit-learn's ``"scale"`` on
standardised features), so one grid fits every encoding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.metrics import precision_recall_fscore_support
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils.validation import check_is_fitted

from fjoin_env.formations import viewing_bin
from perception.features import GroupLike, PoseFeatures, as_groups, float32_precision, mirror_group

DEFAULT_C_GRID: tuple[float, ...] = (1.0, 10.0, 100.0)
DEFAULT_GAMMA_GRID: tuple[float, ...] = (0.3, 1.0, 3.0)  # x 1 / n_features
JOINT_SEPARATOR = "/"
_all = np.logical_and.reduce  # ndarray.all without its Python wrapper (per-frame calls)
MIRRORS: tuple[str, ...] = ("formation", "angle", "joint")  # what the labels say


def joint_label(formation: str, angle_bin: int) -> str:
    """The joint class name of a formation and a viewing-angle bin, e.g. ``"triangle/-30"``."""
    return f"{formation}{JOINT_SEPARATOR}{int(angle_bin)}"


def mirror_label(label: Any, kind: str, formation: str | None = None) -> Any:
    """The label of a group's mirror image.

    ``kind`` says what ``label`` is: a ``"formation"`` (unchanged: every formation stays what it
    is in a mirror), an ``"angle"`` bin of a group whose ``formation`` is given, or a
    ``"joint"`` label. A viewing-angle bin keeps its value except for face-to-face, whose
    folding (:func:`fjoin_env.formations.viewing_angle`) tells the two mirror views apart:
    there the bin changes sign (and +90 folds back onto -90).
    """
    if kind == "formation":
        return label
    if kind == "angle":
        if formation is None:
            raise ValueError("mirroring an angle label needs the group's formation")
        return viewing_bin(formation, -int(label)) if formation == "face-to-face" else label
    if kind == "joint":
        name, angle = split_joint_label(label)
        return joint_label(name, viewing_bin(name, -angle)) if name == "face-to-face" else label
    raise ValueError(f"unknown label kind {kind!r}; choose one of {MIRRORS}")


def split_joint_label(label: str) -> tuple[str, int]:
    """Inverse of :func:`joint_label`."""
    formation, sep, angle = str(label).rpartition(JOINT_SEPARATOR)
    if not sep:
        raise ValueError(f"not a joint label (formation/angle): {label!r}")
    return formation, int(angle)


class SVMClassifier(ClassifierMixin, BaseEstimator):
    """RBF SVC on pose features with C and gamma tuned by cross-validation in ``fit``.

    Parameters
    ----------
    features : the encoding (default ``PoseFeatures()``, the paper's); cloned in ``fit``.
    C_grid : values of C searched.
    gamma_grid : values of gamma searched, in multiples of ``1 / n_features``.
    cv : stratified folds of the search (and of the calibration).
    calibrate : also fit ``CalibratedClassifierCV`` so that ``predict_proba`` works.
    mirror : train on every group's mirror image too, with labels of this kind
        (``"formation"``, ``"angle"``, ``"joint"``, see :func:`mirror_label`); ``None``: not.
    round_support_vectors : keep the fitted support vectors at float32 precision (still
        float64 arrays, which libsvm needs): the model file's largest array then compresses
        to about half, and the decisions move by about 1e-7 of the kernel's scale. ``predict``
        is this rounded SVC's own.
    n_jobs : workers of the grid search.
    random_state : seed of the fold shuffling.
    """

    def __init__(
        self,
        features: PoseFeatures | None = None,
        C_grid: Sequence[float] = DEFAULT_C_GRID,
        gamma_grid: Sequence[float] = DEFAULT_GAMMA_GRID,
        cv: int = 3,
        calibrate: bool = True,
        mirror: str | None = None,
        round_support_vectors: bool = False,
        n_jobs: int | None = None,
        random_state: int = 0,
    ) -> None:
        self.features = features
        self.C_grid = C_grid
        self.gamma_grid = gamma_grid
        self.cv = cv
        self.calibrate = calibrate
        self.mirror = mirror
        self.round_support_vectors = round_support_vectors
        self.n_jobs = n_jobs
        self.random_state = random_state

    def fit(self, X: Sequence[GroupLike], y: Sequence[Any]) -> SVMClassifier:
        """Encode ``X``, search C and gamma, fit the best SVC (and its calibration)."""
        self._check_params()
        labels = np.asarray(list(y))
        if len(labels) != len(X):
            raise ValueError(f"{len(X)} groups but {len(labels)} labels")
        classes, counts = np.unique(labels, return_counts=True)
        if len(classes) < 2:
            raise ValueError(
                f"an SVM classifier needs at least two classes, got {classes.tolist()}"
            )
        folds = int(self.cv)
        if counts.min() < folds:
            raise ValueError(
                f"class {classes[np.argmin(counts)]!r} has {counts.min()} samples; "
                f"cross-validation with cv={folds} needs at least {folds} per class"
            )
        self.features_ = clone(self.features) if self.features is not None else PoseFeatures()
        Z = self.features_.fit(X).transform(X)
        n_features = Z.shape[1]
        grid = {
            "svc__C": [float(c) for c in self.C_grid],
            "svc__gamma": [float(g) / n_features for g in self.gamma_grid],
        }
        splitter: Any = StratifiedKFold(folds, shuffle=True, random_state=self.random_state)
        if self.mirror is not None:
            groups = as_groups(X)
            twins = [mirror_group(g) for g in groups]
            mirrored = [
                mirror_label(label, self.mirror, g.formation)
                for label, g in zip(labels.tolist(), groups, strict=True)
            ]
            # Each fold holds a group and its twin on the same side.
            n = len(Z)
            splitter = [
                (np.concatenate([train, train + n]), np.concatenate([test, test + n]))
                for train, test in splitter.split(Z, labels)
            ]
            Z = np.vstack([Z, self.features_.transform(twins)])
            labels = np.concatenate([labels, np.asarray(mirrored)])
        search = GridSearchCV(
            _numeric_pipeline(),
            grid,
            scoring="f1_weighted",
            cv=splitter,
            n_jobs=self.n_jobs,
            refit=False,
        )
        search.fit(Z, labels)
        best = dict(search.best_params_)
        self.best_params_ = {"C": best["svc__C"], "gamma": best["svc__gamma"]}
        self.cv_score_ = float(search.best_score_)
        self.search_results_ = [
            {
                "C": float(p["svc__C"]),
                "gamma": float(p["svc__gamma"]),
                "f1": float(m),
                "std": float(s),
            }
            for p, m, s in zip(
                search.cv_results_["params"],
                search.cv_results_["mean_test_score"],
                search.cv_results_["std_test_score"],
                strict=True,
            )
        ]
        tuned = _numeric_pipeline().set_params(**best)
        if self.calibrate:
            self.calibrated_ = CalibratedClassifierCV(
                tuned, method="sigmoid", cv=splitter, ensemble=False
            ).fit(Z, labels)
            numeric = self.calibrated_.calibrated_classifiers_[0].estimator
        else:
            self.calibrated_ = None
            numeric = tuned.fit(Z, labels)
        if self.round_support_vectors:
            svc = numeric["svc"]
            svc.support_vectors_ = float32_precision(svc.support_vectors_)
        self.pipeline_ = Pipeline(
            [("features", self.features_), ("scale", numeric["scale"]), ("svc", numeric["svc"])]
        )
        self.classes_ = numeric["svc"].classes_
        self.n_support_vectors_ = int(numeric["svc"].support_vectors_.shape[0])
        self._compiled: CompiledRBF | None = None
        return self

    def predict(self, X: Sequence[GroupLike]) -> np.ndarray:
        """The SVC's class per group (computed by :class:`CompiledRBF`, the same classes)."""
        compiled = self.compiled()
        Z = self.features_.transform(X)
        if len(Z) == 0:
            return self.classes_[:0].copy()
        return self.classes_[compiled.predict_index(Z)]

    def compiled(self) -> CompiledRBF:
        """The fitted scaler and SVC as a :class:`CompiledRBF` (built once, then cached)."""
        compiled = getattr(self, "_compiled", None)
        if compiled is None:
            check_is_fitted(self, "pipeline_")
            compiled = CompiledRBF(self.pipeline_["scale"], self.pipeline_["svc"])
            self._compiled = compiled
        return compiled

    def __setstate__(self, state: dict[str, Any]) -> None:
        state.setdefault("mirror", None)  # model files from before mirror training
        state.setdefault("round_support_vectors", False)
        super().__setstate__(state)

    def __getstate__(self) -> dict[str, Any]:
        # The compiled predictor is a cache of arrays the SVC already holds: never saved.
        state = super().__getstate__()
        state.pop("_compiled", None)
        return state

    def decision_function(self, X: Sequence[GroupLike]) -> np.ndarray:
        check_is_fitted(self, "pipeline_")
        return self.pipeline_.decision_function(X)

    def predict_proba(self, X: Sequence[GroupLike]) -> np.ndarray:
        """Calibrated class probabilities ``(n, n_classes)`` in ``classes_`` order."""
        check_is_fitted(self, "pipeline_")
        if self.calibrated_ is None:
            raise AttributeError("predict_proba needs calibrate=True when fitting")
        proba = self.calibrated_.predict_proba(self.features_.transform(X))
        # CalibratedClassifierCV orders by its own classes_, the same sorted labels as the SVC.
        return proba

    def _check_params(self) -> None:
        if not self.C_grid or any(float(c) <= 0 for c in self.C_grid):
            raise ValueError(f"C_grid must be non-empty and positive, got {self.C_grid}")
        if not self.gamma_grid or any(float(g) <= 0 for g in self.gamma_grid):
            raise ValueError(f"gamma_grid must be non-empty and positive, got {self.gamma_grid}")
        if int(self.cv) < 2:
            raise ValueError(f"cv must be at least 2, got {self.cv}")
        if self.mirror is not None and self.mirror not in MIRRORS:
            raise ValueError(f"mirror must be None or one of {MIRRORS}, got {self.mirror!r}")


class CompiledRBF:
    """``StandardScaler`` + RBF ``SVC`` prediction in numpy, the same classes as ``SVC.predict``.

    libsvm's multi-class decision is one-vs-one: for classes ``i < j`` (in ``classes_`` order,
    pair ``p`` running (0, 1), (0, 2), ..., (1, 2), ...) the value
    ``sum_{s in i} a[j-1, s] K(x, s) + sum_{s in j} a[i, s] K(x, s) + b[p]``
    (``a`` the dual coefficients, ``b`` the intercepts, ``K`` the kernel
    ``exp(-gamma |x - s|^2)``) votes for ``i`` when positive and for ``j`` otherwise; the class
    with most votes wins, the first in ``classes_`` order on a tie. Here the squared distances
    are one matrix product (``|z|^2 + |s|^2 - 2 z.s``); every class's share
    ``sum_{s in c} a[r, s] K(x, s)`` of every coefficient row ``r`` is one batched product over
    the classes' support vectors (padded with zeros to the largest class), and the vote a
    ``bincount``. libsvm sums ``(z - s)^2`` and the products one by one instead, so the
    decision values differ in rounding only (below 1e-11 on the shipped models); a vote could
    flip only on a decision that close to zero.

    One sample at a time (the Perceiver's frames), when the support vectors are float32
    numbers (``SVMClassifier(round_support_vectors=True)``, the shipped models), the product
    ``z.s`` - reading the support vectors, the bulk of the time and of the memory traffic a
    frame - is first made in float32 from a float32 copy, half the bytes, and every decision
    value comes with a bound on how far it can lie from the float64 one (the dot products'
    worst-case rounding, ``(n + 1) u |z| |s|``, carried through the kernel and the
    coefficients). When every decision is farther from zero than its bound, the votes - the
    signs - are the float64 computation's, so is the class; otherwise the float64
    computation decides (on the shipped models: 4 and 1 of 137 groups of rendered frames for
    the formation and the angle SVM, 3 % and 1.5 % of samples drawn across the decision
    boundaries; the float32 decisions lay within 4 % of their bounds of the float64 ones).
    Either way the class is the one the float64 path gives.
    """

    BLOCK = 128  # samples per block: the padded kernel of a block stays a few megabytes

    def __init__(self, scaler: StandardScaler, svc: SVC) -> None:
        check_is_fitted(svc, "support_vectors_")
        if svc.kernel != "rbf" or getattr(svc, "_sparse", False):
            raise ValueError(f"CompiledRBF needs a dense RBF SVC, got kernel={svc.kernel!r}")
        if getattr(svc, "break_ties", False):
            raise ValueError("CompiledRBF reproduces break_ties=False (libsvm's vote) only")
        sv = np.ascontiguousarray(svc.support_vectors_, dtype=np.float64)
        n_sv, n_features = sv.shape
        self.mean = (
            np.asarray(scaler.mean_, dtype=np.float64)
            if getattr(scaler, "with_mean", True)
            else np.zeros(n_features)
        )
        self.scale = (
            np.asarray(scaler.scale_, dtype=np.float64)
            if getattr(scaler, "with_std", True)
            else np.ones(n_features)
        )
        self.gamma = float(svc._gamma)
        self.support_vectors_t = np.ascontiguousarray(sv.T)
        self.support_sq = np.einsum("ij,ij->i", sv, sv)
        # libsvm's raw coefficients and intercepts (scikit-learn flips the public ones of a
        # two-class SVC; the private copies are what its predict passes to libsvm).
        coef = np.asarray(svc._dual_coef_, dtype=np.float64)  # (k - 1, n_sv)
        self.intercept = np.asarray(svc._intercept_, dtype=np.float64)
        counts = np.asarray(svc.n_support_, dtype=np.int64)
        k = self.n_classes = len(counts)
        pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
        if len(pairs) != len(self.intercept) or coef.shape != (k - 1, n_sv):
            raise ValueError(
                f"an SVC of {k} classes needs {len(pairs)} intercepts and ({k - 1}, {n_sv}) "
                f"coefficients, got {len(self.intercept)} and {coef.shape}"
            )
        # Support vectors of class c sit at starts[c] : starts[c] + counts[c]; the padding
        # points at an extra zero kernel value (index n_sv).
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        width = max(int(counts.max()), 1) if k else 1
        self.padded_index = np.full((k, width), n_sv, dtype=np.int64)
        for c in range(k):
            self.padded_index[c, : counts[c]] = np.arange(starts[c], starts[c] + counts[c])
        coef_ext = np.concatenate([coef, np.zeros((k - 1, 1))], axis=1)
        self.class_coef = np.ascontiguousarray(coef_ext[:, self.padded_index].transpose(1, 0, 2))
        self.first = np.array([i for i, _ in pairs], dtype=np.int64)
        self.second = np.array([j for _, j in pairs], dtype=np.int64)
        # share[c, r] flattened: pair (i, j) reads share[i, j - 1] and share[j, i].
        self.from_first = self.first * (k - 1) + self.second - 1
        self.from_second = self.second * (k - 1) + self.first
        self._setup_float32(sv)

    def _setup_float32(self, sv: np.ndarray) -> None:
        # The float32 first pass of one sample (class docstring); None when the support
        # vectors are not float32 numbers, whose products float32 could not bound this way.
        sv32 = sv.astype(np.float32)
        self.support_vectors_t32: np.ndarray | None = None
        norms = np.sqrt(self.support_sq)
        if (
            self.n_classes < 2
            or not np.array_equal(sv32.astype(np.float64), sv)
            or norms.min(initial=np.inf) < 1e-6
        ):
            return
        self.support_vectors_t32 = np.ascontiguousarray(sv32.T)
        n = sv.shape[1]
        u32, u64 = 2.0**-24, 2.0**-53  # unit roundoffs
        gamma32 = (n + 1) * u32 / (1.0 - (n + 1) * u32)  # z's rounding to float32 + n terms
        gamma64 = n * u64 / (1.0 - n * u64)  # the float64 product's own rounding
        # |d2_float32_pass - d2_float64| <= d2_slope |z| |s| from the products, plus the
        # float64 roundings (d2_rounding below).
        self.d2_slope = 2.0 * (gamma32 + gamma64) * 1.001
        self.support_norm_max = float(np.sqrt(self.support_sq.max(initial=0.0)))
        self.support_sq_max = float(self.support_sq.max(initial=0.0))
        self.gamma_support_sq = self.gamma * self.support_sq
        # The float64 roundings of the distances in either computation (a few operations on
        # terms up to |z|^2 + |s|^2 + 2 |z| |s|, and the n-term |z|^2), generously.
        self.d2_rounding = (2 * n + 16) * u64
        # The bound's sum over each class's support vectors, sum |a| |s| K, as a float32
        # product (half the bytes; BOUND_GROWTH covers its rounding); sum |a| K is at most
        # that over the smallest |s|.
        norm = np.concatenate([norms, [0.0]])[self.padded_index]
        weights = np.abs(self.class_coef) * norm[:, None, :]
        self.bound_coef32 = np.ascontiguousarray(weights, dtype=np.float32)
        # The same sums with every kernel value at its largest, 1 (the float32 pass clips the
        # exponent at 0), per pair: a constant bound, looser, that most samples clear already
        # (98 and 91 % of the formation and angle SVMs' rendered groups), so that the
        # per-sample sums are only formed when it is not enough. BOUND_GROWTH covers the
        # rounding of these float64 sums of positive terms as well.
        whole = np.add.reduce(weights, axis=2).reshape(-1)
        self.bound_at_one = whole[self.from_first] + whole[self.from_second]
        self.inverse_norm_min = 1.0 / float(norms.min())
        self.intercept_slack = self.SHARE_SLACK * np.abs(self.intercept) + self.BOUND_FLOOR

    # Generous margins for what the bound's main terms leave out: the float64 rounding of the
    # sums of a K (relative to sum |a| K), the float32 rounding of the bound's own sums
    # (relative: positive terms, a few thousand at most, u = 6e-8 each) and kernel values
    # below float32's range (absolute).
    SHARE_SLACK = 1e-9
    BOUND_GROWTH = 1.001
    BOUND_FLOOR = 1e-25

    def _certain_index(self, z: np.ndarray) -> int | None:
        """The class of one standardised sample ``z (n_features,)`` from the float32 pass, or
        ``None`` when a decision lies within its bound of zero (class docstring)."""
        zz = float(z @ z)
        z_norm = math.sqrt(zz)
        assert self.support_vectors_t32 is not None  # predict_index calls only when it is
        zs = z.astype(np.float32) @ self.support_vectors_t32
        # -gamma |z - s|^2 = 2 gamma z.s - gamma |s|^2 - gamma |z|^2, clipped at 0 as the
        # distance is, into a buffer one longer whose last value is the padding's 0.
        kernel = np.empty(len(zs) + 1)
        exponent = kernel[:-1]
        np.multiply(zs, 2.0 * self.gamma, out=exponent, dtype=np.float64)
        exponent -= self.gamma_support_sq
        exponent -= self.gamma * zz
        np.minimum(exponent, 0.0, out=exponent)
        np.exp(exponent, out=exponent)
        kernel[-1] = 0.0
        padded = kernel[self.padded_index]  # (k, width)
        # Each class's share of every coefficient row (as _decision's), then every pair's.
        share = np.matmul(self.class_coef, padded[..., None]).reshape(-1)
        decision = share[self.from_first] + share[self.from_second] + self.intercept
        # |d2' - d2| <= slope |z| |s| + slack; |K' - K| <= K' expm1(gamma |d2' - d2|)
        # <= K' y exp(y_max) for y = gamma |d2' - d2|; the float32 sum grows by BOUND_GROWTH;
        # the terms in sum |a| K (slack, SHARE_SLACK) read it as sum |a| |s| K / min |s|.
        slack = self.d2_rounding * (zz + self.support_sq_max + 2.0 * z_norm * self.support_norm_max)
        y_max = self.gamma * (self.d2_slope * z_norm * self.support_norm_max + slack)
        grow = self.gamma * math.exp(y_max) * self.BOUND_GROWTH
        per_weighted = grow * self.d2_slope * z_norm + self.inverse_norm_min * (
            grow * slack + self.SHARE_SLACK * self.BOUND_GROWTH
        )
        margin = np.abs(decision)  # a NaN is never certain: every comparison with it is False
        if not _all(margin > self.bound_at_one * per_weighted + self.intercept_slack):
            # The constant bound is not enough: the per-sample one, sum |a| |s| K'.
            weighted = np.matmul(self.bound_coef32, padded.astype(np.float32)[..., None])
            weighted = weighted.reshape(-1).astype(np.float64)
            bound = weighted[self.from_first] + weighted[self.from_second]
            if not _all(margin > bound * per_weighted + self.intercept_slack):
                return None
        winner = np.where(decision > 0.0, self.first, self.second)
        return int(np.bincount(winner, minlength=self.n_classes).argmax())

    def decision_ovo(self, X: np.ndarray) -> np.ndarray:
        """libsvm's one-vs-one decision values ``(n, n_pairs)`` of raw (unscaled) features."""
        Z = (np.asarray(X, dtype=np.float64) - self.mean) / self.scale
        return self._decision(Z)

    def _decision(self, Z: np.ndarray) -> np.ndarray:
        # Float64 decisions of standardised features.
        d2 = (
            np.einsum("ij,ij->i", Z, Z)[:, None]
            + self.support_sq
            - 2.0 * (Z @ self.support_vectors_t)
        )  # |z - s|^2, clipped at 0 against cancellation below
        kernel = np.exp(-self.gamma * np.maximum(d2, 0.0))  # (n, n_sv)
        kernel = np.concatenate([kernel, np.zeros((len(Z), 1))], axis=1)[:, self.padded_index]
        share = np.matmul(self.class_coef, kernel[..., None])  # (n, k, k - 1, 1)
        share = share.reshape(len(Z), -1)
        return share[:, self.from_first] + share[:, self.from_second] + self.intercept

    def predict_index(self, X: np.ndarray) -> np.ndarray:
        """Index into ``classes_`` of the SVC's prediction for each row of raw features."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != len(self.mean):
            raise ValueError(f"expected features (n, {len(self.mean)}), got {X.shape}")
        if self.n_classes < 2 or len(X) == 0:
            return np.zeros(len(X), dtype=np.int64)
        if len(X) == 1:
            # One sample a frame (the Perceiver): the float32 pass when it is certain, else
            # the same arithmetic as a block's.
            Z = (X - self.mean) / self.scale
            if self.support_vectors_t32 is not None:
                certain = self._certain_index(Z[0])
                if certain is not None:
                    return np.array([certain], dtype=np.int64)
            decision = self._decision(Z)[0]
            winner = np.where(decision > 0.0, self.first, self.second)
            return np.bincount(winner, minlength=self.n_classes).argmax(axis=0, keepdims=True)
        out = np.empty(len(X), dtype=np.int64)
        for at in range(0, len(X), self.BLOCK):
            Z = (X[at : at + self.BLOCK] - self.mean) / self.scale
            out[at : at + len(Z)] = self._vote(self._decision(Z))
        return out

    def _vote(self, decision: np.ndarray) -> np.ndarray:
        # libsvm's vote: each pair's winner gets one; the first class with most votes wins.
        n, k = len(decision), self.n_classes
        winner = np.where(decision > 0.0, self.first, self.second)
        offsets = k * np.arange(n)[:, None]
        votes = np.bincount((winner + offsets).ravel(), minlength=n * k).reshape(n, k)
        return np.argmax(votes, axis=1)


def _numeric_pipeline() -> Pipeline:
    return Pipeline([("scale", StandardScaler()), ("svc", SVC(kernel="rbf"))])


def formation_classifier(**params: Any) -> SVMClassifier:
    """The F-formation SVM (paper's encoding unless ``features=`` says otherwise)."""
    params.setdefault("features", PoseFeatures())
    return SVMClassifier(**params)


def angle_classifier(**params: Any) -> SVMClassifier:
    """The approach-angle SVM; its groups must carry their formation (an extra feature)."""
    features = params.pop("features", None)
    if features is None:
        features = PoseFeatures(formation_feature=True)
    elif not features.formation_feature:
        features = clone(features).set_params(formation_feature=True)
    return SVMClassifier(features=features, **params)


def joint_classifier(**params: Any) -> SVMClassifier:
    """The joint formation + angle SVM; labels from :func:`joint_label`."""
    params.setdefault("features", PoseFeatures())
    return SVMClassifier(**params)


def per_class_scores(
    y_true: Sequence[Any], y_pred: Sequence[Any], labels: Sequence[Any] | None = None
) -> dict[str, Any]:
    """Precision, recall, F1 and support per class, their weighted average, and accuracy.

    The paper's tables report the weighted average F1 ("we use weighted avg. F1 score and
    accuracy interchangeably").
    """
    y_true = [str(v) for v in y_true]
    y_pred = [str(v) for v in y_pred]
    if len(y_true) != len(y_pred):
        raise ValueError(f"{len(y_true)} true labels but {len(y_pred)} predictions")
    if not y_true:
        raise ValueError("per_class_scores needs at least one sample")
    names = [str(v) for v in labels] if labels is not None else sorted(set(y_true))
    p, r, f, s = precision_recall_fscore_support(y_true, y_pred, labels=names, zero_division=0)
    wp, wr, wf, _ = precision_recall_fscore_support(
        y_true, y_pred, labels=names, average="weighted", zero_division=0
    )
    return {
        "per_class": {
            n: {
                "precision": float(p[k]),
                "recall": float(r[k]),
                "f1": float(f[k]),
                "support": int(s[k]),
            }
            for k, n in enumerate(names)
        },
        "weighted": {"precision": float(wp), "recall": float(wr), "f1": float(wf)},
        "accuracy": float(np.mean(np.array(y_true) == np.array(y_pred))),
    }
