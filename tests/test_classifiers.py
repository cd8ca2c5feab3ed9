"""The SVM classifiers: tuning on the training data, the formation feature, joint labels."""

from __future__ import annotations

import numpy as np
import pytest
from _poses import formation_view
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from fjoin_env.formations import PAPER_FORMATIONS, VIEW_BINS_DEG, viewing_bin
from perception.classifiers import (
    SVMClassifier,
    angle_classifier,
    formation_classifier,
    joint_classifier,
    joint_label,
    per_class_scores,
    split_joint_label,
)
from perception.features import PoseFeatures, with_formations

SMALL = {"C_grid": (10.0,), "gamma_grid": (1.0,), "cv": 2}


@pytest.fixture(scope="module")
def views() -> tuple[list[np.ndarray], list[str], list[int]]:
    rng = np.random.default_rng(11)
    groups, kinds, bins = [], [], []
    for kind in PAPER_FORMATIONS:
        for angle in VIEW_BINS_DEG:
            for _ in range(10):
                seen = angle + float(rng.normal(0.0, 4.0))
                groups.append(formation_view(kind, seen, float(rng.uniform(2.0, 5.0)), rng))
                kinds.append(kind)
                bins.append(viewing_bin(kind, float(angle)))
    return groups, kinds, bins


def test_formation_classifier_tunes_and_predicts(views) -> None:
    groups, kinds, _ = views
    clf = formation_classifier(C_grid=(1.0, 10.0), gamma_grid=(1.0,), cv=2)
    # Interleaved rows: every (formation, angle) cell is in both halves.
    train, test = slice(0, None, 2), slice(1, None, 2)
    clf.fit(groups[train], kinds[train])
    assert clf.best_params_["C"] in (1.0, 10.0) and len(clf.search_results_) == 2
    assert clf.best_params_["gamma"] == pytest.approx(1.0 / clf.features_.n_output_features_)
    pred = clf.predict(groups[test])
    assert np.mean(pred == np.array(kinds[test])) > 0.8  # chance: 0.25
    proba = clf.predict_proba(groups[test])
    assert proba.shape == (len(pred), 4)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert clf.classes_.tolist() == sorted(PAPER_FORMATIONS)


def test_angle_classifier_uses_the_formation(views) -> None:
    groups, kinds, bins = views
    clf = angle_classifier(**SMALL).fit(with_formations(groups, kinds), bins)
    assert clf.features_.formation_feature
    assert clf.features_.get_feature_names_out()[-1] == "formation_triangle"
    with pytest.raises(ValueError, match="needs each group's formation"):
        clf.predict(groups[:3])
    pred = clf.predict(with_formations(groups, kinds))
    assert np.mean(pred == np.array(bins)) > 0.8  # training data: a sanity check of the plumbing
    # an angle classifier given a paper-encoding PoseFeatures still gets the formation column
    assert angle_classifier(features=PoseFeatures()).features.formation_feature


def test_joint_classes_come_from_the_data(views) -> None:
    groups, kinds, bins = views
    labels = [joint_label(k, b) for k, b in zip(kinds, bins, strict=True)]
    clf = joint_classifier(calibrate=False, **SMALL).fit(groups, labels)
    assert len(clf.classes_) == 27  # face-to-face +90 folds onto -90
    assert "face-to-face/90" not in clf.classes_
    with pytest.raises(AttributeError, match="calibrate=True"):
        clf.predict_proba(groups[:2])
    assert split_joint_label(joint_label("L-shaped", -30)) == ("L-shaped", -30)
    with pytest.raises(ValueError):
        split_joint_label("triangle")


def test_estimator_contract(views) -> None:
    groups, kinds, _ = views
    clf = formation_classifier(**SMALL)
    assert clone(clf).get_params()["C_grid"] == (10.0,)
    assert not [k for k in vars(clf) if k.endswith("_")]
    with pytest.raises(NotFittedError):
        clf.predict(groups[:2])
    with pytest.raises(ValueError, match="at least two classes"):
        SVMClassifier(**SMALL).fit(groups[:4], ["triangle"] * 4)
    with pytest.raises(ValueError, match="needs at least 2 per class"):
        SVMClassifier(**SMALL).fit(groups[:5], ["a", "a", "b", "b", "c"])
    with pytest.raises(ValueError, match="C_grid"):
        SVMClassifier(C_grid=()).fit(groups, kinds)
    with pytest.raises(ValueError, match="3 groups but 2 labels"):
        SVMClassifier(**SMALL).fit(groups[:3], kinds[:2])


def test_fit_is_deterministic(views) -> None:
    groups, kinds, _ = views
    a = formation_classifier(**SMALL).fit(groups, kinds)
    b = formation_classifier(**SMALL).fit(groups, kinds)
    np.testing.assert_array_equal(a.decision_function(groups), b.decision_function(groups))


def test_per_class_scores() -> None:
    s = per_class_scores(["a", "a", "b", "b"], ["a", "b", "b", "b"])
    assert s["per_class"]["a"] == {
        "precision": 1.0,
        "recall": 0.5,
        "f1": pytest.approx(2 / 3),
        "support": 2,
    }
    assert s["accuracy"] == 0.75
    assert s["weighted"]["f1"] == pytest.approx((2 / 3 + 0.8) / 2)
    with pytest.raises(ValueError):
        per_class_scores([], [])


@pytest.mark.parametrize("classes", [2, 4, 27])
def test_compiled_prediction_is_the_svcs(views, classes) -> None:
    groups, kinds, bins = views
    if classes == 27:
        labels = [joint_label(k, b) for k, b in zip(kinds, bins, strict=True)]
    elif classes == 4:
        labels = list(kinds)
    else:  # two classes: scikit-learn flips the public coefficients, libsvm's stay
        labels = ["triangle" if k == "triangle" else "other" for k in kinds]
    train, test = slice(0, None, 2), slice(1, None, 2)
    clf = SVMClassifier(calibrate=False, **SMALL).fit(groups[train], labels[train])
    Z = clf.features_.transform(groups[test] + groups[train])
    reference = clf.pipeline_[1:].predict(Z)  # scaler + scikit-learn's SVC.predict
    np.testing.assert_array_equal(clf.predict(groups[test] + groups[train]), reference)
    svc = clf.pipeline_["svc"]
    svc.decision_function_shape = "ovo"
    expected = svc.decision_function(clf.pipeline_["scale"].transform(Z)).reshape(len(Z), -1)
    svc.decision_function_shape = "ovr"
    ovo = clf.compiled().decision_ovo(Z)
    if classes == 2:
        ovo = -ovo  # scikit-learn's two-class decision is libsvm's, negated
    np.testing.assert_allclose(ovo, expected, atol=1e-9)
    assert clf.predict([]).shape == (0,)


def test_compiled_predictor_is_not_saved(views, tmp_path) -> None:
    from perception.model_io import load_model, save_model

    groups, kinds, _ = views
    clf = formation_classifier(calibrate=False, **SMALL).fit(groups, kinds)
    clf.predict(groups[:3])  # builds the cache
    assert "_compiled" not in clf.__getstate__()
    loaded = load_model(save_model(clf, tmp_path / "f.fjm"))
    np.testing.assert_array_equal(loaded.predict(groups), clf.predict(groups))


def test_mirror_labels() -> None:
    from perception.classifiers import mirror_label

    assert mirror_label("triangle", "formation") == "triangle"
    assert mirror_label(-60, "angle", "L-shaped") == -60
    # face-to-face's fold tells the two mirror views apart: the bin changes sign
    assert mirror_label(-60, "angle", "face-to-face") == 60
    assert mirror_label(-90, "angle", "face-to-face") == -90
    assert mirror_label("face-to-face/30", "joint") == "face-to-face/-30"
    assert mirror_label("side-by-side/30", "joint") == "side-by-side/30"
    with pytest.raises(ValueError, match="formation"):
        mirror_label(30, "angle")
    with pytest.raises(ValueError, match="mirror must be"):
        SVMClassifier(mirror="flip", **SMALL).fit([np.zeros((2, 17, 3))] * 4, [0, 1, 0, 1])


def test_mirror_training_keeps_twins_in_one_fold(views) -> None:
    groups, kinds, bins = views
    labels = [joint_label(k, b) for k, b in zip(kinds, bins, strict=True)]
    clf = joint_classifier(calibrate=True, mirror="joint", **SMALL).fit(groups, labels)
    assert clf.n_support_vectors_ > 0 and len(clf.classes_) == 27
    assert np.mean(clf.predict(groups) == np.array(labels)) > 0.8
    assert clf.predict_proba(groups[:3]).shape == (3, 27)  # calibrated on twin-aware folds


def test_rounded_support_vectors_are_float32_values(views) -> None:
    groups, kinds, _ = views
    clf = formation_classifier(calibrate=False, round_support_vectors=True, **SMALL)
    clf.fit(groups, kinds)
    sv = clf.pipeline_["svc"].support_vectors_
    assert sv.dtype == np.float64
    np.testing.assert_array_equal(sv.astype(np.float32).astype(np.float64), sv)
    Z = clf.features_.transform(groups)
    np.testing.assert_array_equal(clf.predict(groups), clf.pipeline_[1:].predict(Z))


@pytest.mark.parametrize("name", ["formation", "angle"])
def test_one_sample_float32_pass_gives_the_float64_class(name) -> None:
    # The shipped models (float32 support vectors): samples along lines between support
    # vectors, and points on those lines bisected to where the float64 class changes, so both
    # the certain float32 pass and its float64 fallback are exercised; the class is the
    # float64 vote's.
    from perception.perceiver import default_models_dir, load_models

    clf = load_models(default_models_dir())[name]
    compiled = clf.compiled()
    assert compiled.support_vectors_t32 is not None
    sv = compiled.support_vectors_t.T
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, len(sv), (2, 300))
    t = rng.uniform(0.0, 1.0, (300, 1))

    def vote(z: np.ndarray) -> int:
        return int(compiled._vote(compiled._decision(z[None]))[0])

    on_boundaries = []
    for i, j in zip(a[:100], b[:100], strict=True):
        lo, hi, first = 0.0, 1.0, vote(sv[i])
        if vote(sv[j]) == first:
            continue
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if vote((1.0 - mid) * sv[i] + mid * sv[j]) == first else (lo, mid)
        on_boundaries.append((1.0 - lo) * sv[i] + lo * sv[j])
    Z = np.vstack([(1.0 - t) * sv[a] + t * sv[b], sv[a[:50]], *on_boundaries])
    X = Z * compiled.scale + compiled.mean
    # One sample at a time on both sides: on a boundary a batch's float64 sums may round the
    # other way than one sample's.
    reference = np.array([vote((x - compiled.mean) / compiled.scale) for x in X])
    one_by_one = np.array([compiled.predict_index(x[None])[0] for x in X])
    np.testing.assert_array_equal(one_by_one, reference)
    certain = [compiled._certain_index((x - compiled.mean) / compiled.scale) for x in X]
    assert sum(c is None for c in certain) >= 1  # the fallback ran
    assert sum(c is not None for c in certain) >= len(X) // 2
    assert len(set(reference.tolist())) >= 2


@pytest.mark.parametrize("name", ["formation", "angle"])
def test_constant_bound_tier_only_adds_certain_samples_of_the_float64_class(name) -> None:
    # The float32 pass first tries the constant bound (every kernel value at 1), then the
    # per-sample one: certain wherever the per-sample bound alone was, and always the float64
    # vote's class.
    import copy

    from perception.perceiver import default_models_dir, load_models

    compiled = load_models(default_models_dir())[name].compiled()
    sv = compiled.support_vectors_t.T
    rng = np.random.default_rng(4)
    a, b = rng.integers(0, len(sv), (2, 300))
    t = rng.uniform(0.0, 1.0, (300, 1))
    Z = np.vstack(
        [(1.0 - t) * sv[a] + t * sv[b], sv[a[:50]], rng.normal(0.0, 1.0, (50, sv.shape[1]))]
    )
    reference = compiled._vote(compiled._decision(Z))
    per_sample_only = copy.copy(compiled)
    per_sample_only.bound_at_one = np.full_like(compiled.bound_at_one, np.inf)
    constant_only = copy.copy(compiled)
    constant_only.bound_coef32 = np.full_like(compiled.bound_coef32, np.inf)
    both = [compiled._certain_index(z) for z in Z]
    fine = [per_sample_only._certain_index(z) for z in Z]
    coarse = [constant_only._certain_index(z) for z in Z]
    for got, want, f, c in zip(both, reference.tolist(), fine, coarse, strict=True):
        assert got in (None, want)
        assert (got is None) == (f is None and c is None)
    assert sum(c is not None for c in coarse) >= len(Z) // 2  # the constant bound decides most
    assert any(c is None and f is not None for c, f in zip(coarse, fine, strict=True))


def test_float64_support_vectors_skip_the_float32_pass(views) -> None:
    groups, kinds, _ = views
    clf = SVMClassifier(calibrate=False, **SMALL).fit(groups, kinds)
    compiled = clf.compiled()
    assert compiled.support_vectors_t32 is None  # not float32 numbers: no bound holds
    Z = clf.features_.transform(groups)
    one_by_one = [compiled.predict_index(z[None])[0] for z in Z]
    np.testing.assert_array_equal(one_by_one, compiled.predict_index(Z))


def test_ring_encoding_trains_mirrored_and_routes_the_cascade(views) -> None:
    # The encoding fjoin train perception may choose: trained on mirror images too, predicted
    # through CompiledRBF (the SVC's classes), and formation + angle share it as the
    # Perceiver's cascade needs (the angle's formation one-hot last).
    from perception.model_io import load_default
    from perception.perceiver import svm_route

    shipped = load_default("formation").features_
    features = PoseFeatures(
        encoding="geometric_ring", orientation=shipped.orientation, ground=shipped.ground
    )
    groups, kinds, bins = (list(v)[::2] for v in views)  # every cell, half the groups
    options = {**SMALL, "calibrate": False}
    form = formation_classifier(features=features, mirror="formation", **options)
    form.fit(groups, kinds)
    angle = angle_classifier(features=features, mirror="angle", **options)
    angle.fit(with_formations(groups, kinds), bins)
    pred = form.predict(groups)
    np.testing.assert_array_equal(
        pred, form.pipeline_[1:].predict(form.features_.transform(groups))
    )
    assert np.mean(pred == np.array(kinds)) > 0.8  # chance: 0.25
    assert angle.features_.get_feature_names_out()[-5] == "facing_side"
    assert svm_route({"formation": form, "angle": angle}) == "cascade"
