"""GroupOutlierCRF: the scikit-learn contract on sequences, learning, and the metrics."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from _poses import group_outlier_frame
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import GridSearchCV, KFold

from perception.crf import (
    GroupOutlierCRF,
    group_outlier_scores,
    sequence_accuracy,
    sequence_features,
)
from perception.keypoints import Detections, Pose


@pytest.fixture(scope="module")
def frames() -> tuple[list[np.ndarray], list[list[str]]]:
    rng = np.random.default_rng(7)
    data = [group_outlier_frame(rng) for _ in range(160)]
    return [d[0] for d in data], [d[1] for d in data]


@pytest.fixture(scope="module")
def fitted(frames: tuple[list[np.ndarray], list[list[str]]]) -> GroupOutlierCRF:
    X, y = frames
    return GroupOutlierCRF(max_iterations=60).fit(X[:120], y[:120])


def test_init_only_stores_params_and_clone_works() -> None:
    crf = GroupOutlierCRF(feature_set="extended", c1=0.5, c2=0.01, max_iterations=10)
    assert crf.get_params() == {
        "feature_set": "extended",
        "c1": 0.5,
        "c2": 0.01,
        "max_iterations": 10,
        "all_possible_transitions": True,
        "image_size": (640, 480),
        "orientation": None,
        "ground": None,
        "mirror": False,
    }
    assert not [k for k in vars(crf) if k.endswith("_")]
    twin = clone(crf)
    assert twin is not crf and twin.get_params() == crf.get_params()


def test_predict_before_fit_raises(frames: tuple[list[np.ndarray], list[list[str]]]) -> None:
    with pytest.raises(NotFittedError):
        GroupOutlierCRF().predict(frames[0][:2])


def test_fit_sets_attributes_and_learns(
    fitted: GroupOutlierCRF, frames: tuple[list[np.ndarray], list[list[str]]]
) -> None:
    X, y = frames
    assert fitted.classes_.tolist() == ["G", "O"] and fitted.n_sequences_ == 120
    assert isinstance(fitted.model_bytes_, bytes) and len(fitted.model_bytes_) > 1000
    pred = fitted.predict(X[120:])
    assert [len(p) for p in pred] == [len(t) for t in y[120:]]
    scores = group_outlier_scores(y[120:], pred)
    assert scores["macro_f1"] > 0.9, scores
    assert fitted.score(X[120:], y[120:]) == pytest.approx(scores["macro_f1"])


def test_marginals_are_probabilities(
    fitted: GroupOutlierCRF, frames: tuple[list[np.ndarray], list[list[str]]]
) -> None:
    marg = fitted.predict_marginals(frames[0][120:130])
    for m, seq in zip(marg, frames[0][120:130], strict=True):
        assert m.shape == (len(seq),) and np.all((m >= 0) & (m <= 1))


def test_detections_equal_arrays_and_empty_frames(
    fitted: GroupOutlierCRF, frames: tuple[list[np.ndarray], list[list[str]]]
) -> None:
    kp = frames[0][121]
    det = Detections([Pose(p, 0.9) for p in kp], (640, 480))
    assert fitted.predict([det]) == fitted.predict([kp])
    from perception.features import Group

    assert fitted.predict([Group(kp, (640, 480))]) == fitted.predict([kp])
    empty = Detections([], (640, 480))
    assert fitted.predict([empty, np.zeros((0, 17, 3))]) == [[], []]
    one = fitted.predict([kp[:1]])
    assert len(one) == 1 and len(one[0]) == 1


def test_nan_keypoints_do_not_crash(fitted: GroupOutlierCRF) -> None:
    kp = np.full((3, 17, 3), np.nan)
    assert len(fitted.predict([kp])[0]) == 3


def test_deterministic_and_copyable(frames: tuple[list[np.ndarray], list[list[str]]]) -> None:
    X, y = frames
    a = GroupOutlierCRF(max_iterations=20).fit(X[:40], y[:40])
    b = GroupOutlierCRF(max_iterations=20).fit(X[:40], y[:40])
    assert a.model_bytes_ == b.model_bytes_
    c = copy.deepcopy(a)
    assert c.predict(X[40:50]) == a.predict(X[40:50])


def test_bad_input_is_named(frames: tuple[list[np.ndarray], list[list[str]]]) -> None:
    X, y = frames
    with pytest.raises(ValueError, match="sequence 0 has"):
        GroupOutlierCRF().fit(X[:2], [y[0][:-1], y[1]])
    with pytest.raises(ValueError, match="labels \\['X'\\]"):
        GroupOutlierCRF().fit(X[:1], [["X"] * len(X[0])])
    with pytest.raises(ValueError, match="2 sequences of poses but 1"):
        GroupOutlierCRF().fit(X[:2], y[:1])
    with pytest.raises(ValueError, match="feature_set"):
        GroupOutlierCRF(feature_set="deep").fit(X[:2], y[:2])
    with pytest.raises(TypeError, match="list of sequences"):
        GroupOutlierCRF().fit(X[0], y[0])
    with pytest.raises(ValueError, match=r"\(n, 17, 3\)"):
        GroupOutlierCRF().fit([np.zeros((2, 3))], [["G", "G"]])


def test_booleans_are_accepted_as_labels(frames: tuple[list[np.ndarray], list[list[str]]]) -> None:
    X, y = frames
    as_bool = [[lab == "G" for lab in seq] for seq in y[:30]]
    a = GroupOutlierCRF(max_iterations=10).fit(X[:30], as_bool)
    b = GroupOutlierCRF(max_iterations=10).fit(X[:30], y[:30])
    assert a.model_bytes_ == b.model_bytes_


def test_feature_functions_see_both_neighbours(
    frames: tuple[list[np.ndarray], list[list[str]]],
) -> None:
    kp = frames[0][0]
    for feature_set in ("paper", "extended"):
        tokens = sequence_features(kp, (640, 480), feature_set)
        assert "BOS" in tokens[0] and "EOS" in tokens[-1]
        assert "+1:k0.label" in tokens[0] and "-1:k0.label" in tokens[-1]
        assert tokens[0]["k0.label"] in ("low", "medium", "high", "very_high")
    assert "+1:mutual" in sequence_features(kp, (640, 480), "extended")[0]


def test_grid_search_over_sequences(frames: tuple[list[np.ndarray], list[list[str]]]) -> None:
    X, y = frames
    search = GridSearchCV(
        GroupOutlierCRF(max_iterations=15), {"c1": [0.0, 0.5]}, cv=KFold(2), refit=False
    )
    search.fit(X[:40], y[:40])
    assert set(search.best_params_) == {"c1"}


def test_sequence_accuracy_with_equal_lengths() -> None:
    # sklearn-crfsuite 0.5.0 gets this wrong when all sequences have the same length.
    y_true = [["G", "G", "O"], ["G", "O", "G"]]
    y_pred = [["G", "G", "O"], ["G", "G", "G"]]
    assert sequence_accuracy(y_true, y_pred) == 0.5
    assert sequence_accuracy([["G"], ["O", "G"]], [["G"], ["O", "G"]]) == 1.0
    with pytest.raises(ValueError):
        sequence_accuracy([["G"]], [])


def test_group_outlier_scores_table() -> None:
    s = group_outlier_scores([["G", "G", "O", "O"]], [["G", "O", "O", "O"]])
    assert s["group_precision"] == 1.0 and s["group_recall"] == 0.5
    assert s["outlier_recall"] == 1.0 and s["outlier_precision"] == pytest.approx(2 / 3)
    assert s["macro_f1"] == pytest.approx((2 / 3 + 0.8) / 2)
    assert s["sequence_accuracy"] == 0.0


def test_geometric_feature_set_needs_and_uses_orientation(
    frames: tuple[list[np.ndarray], list[list[str]]],
) -> None:
    from _poses import oriented_poses
    from sklearn.frozen import FrozenEstimator

    from perception.features import OrientationRegressor, view_relative_yaw

    poses, ground, yaw = oriented_poses(300, np.random.default_rng(2))
    reg = OrientationRegressor(hidden=(16,), max_iter=100).fit(
        poses, view_relative_yaw(yaw, ground)
    )
    X, y = frames
    with pytest.raises(ValueError, match="needs orientation"):
        GroupOutlierCRF(feature_set="geometric").fit(X[:10], y[:10])
    crf = GroupOutlierCRF(
        feature_set="geometric", orientation=FrozenEstimator(reg), max_iterations=40
    )
    crf.fit(X[:120], y[:120])
    assert group_outlier_scores(y[120:], crf.predict(X[120:]))["macro_f1"] > 0.8
    tokens = sequence_features(
        X[0], (640, 480), "geometric", (np.ones((len(X[0]), 2)), np.zeros(len(X[0])))
    )
    assert "g.min_vote" in tokens[0] and "+1:g.vote_bin" in tokens[0]
    with pytest.raises(ValueError, match="ground position and yaw"):
        sequence_features(X[0], (640, 480), "geometric")


def test_mirror_training_doubles_the_sequences(
    frames: tuple[list[np.ndarray], list[list[str]]],
) -> None:
    X, y = frames
    crf = GroupOutlierCRF(feature_set="extended", max_iterations=20, mirror=True).fit(X, y)
    assert crf.n_sequences_ == 2 * sum(1 for s in X if len(s))
    assert [len(p) for p in crf.predict(X)] == [len(s) for s in X]
