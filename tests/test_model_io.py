"""Model files: round trips, the format/version check, untrusted types, clear errors."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import skops.io as sio
from _poses import formation_view, group_outlier_frame
from sklearn.linear_model import LogisticRegression

from fjoin_env.formations import PAPER_FORMATIONS
from perception.classifiers import SVMClassifier, formation_classifier
from perception.crf import GroupOutlierCRF
from perception.model_io import (
    FORMAT_VERSION,
    META_NAME,
    SKOPS_NAME,
    MissingModelError,
    ModelFileError,
    load_model,
    read_metadata,
    save_model,
)


@pytest.fixture(scope="module")
def svm() -> tuple[SVMClassifier, list[np.ndarray]]:
    rng = np.random.default_rng(0)
    groups = [formation_view(k, -90.0, 3.0, rng) for k in PAPER_FORMATIONS for _ in range(4)]
    kinds = [k for k in PAPER_FORMATIONS for _ in range(4)]
    clf = formation_classifier(C_grid=(10.0,), gamma_grid=(1.0,), cv=2).fit(groups, kinds)
    return clf, groups


@pytest.fixture(scope="module")
def crf() -> tuple[GroupOutlierCRF, list[np.ndarray]]:
    rng = np.random.default_rng(1)
    frames = [group_outlier_frame(rng) for _ in range(30)]
    X = [f[0] for f in frames]
    model = GroupOutlierCRF(feature_set="extended", max_iterations=10).fit(
        X, [f[1] for f in frames]
    )
    return model, X


def _rewrite(
    src: Path, dst: Path, meta_patch: dict | None = None, payload: bytes | None = None
) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == META_NAME and meta_patch is not None:
                meta = json.loads(data)
                meta.update(meta_patch)
                data = json.dumps(meta).encode()
            if name == SKOPS_NAME and payload is not None:
                data = payload
            zout.writestr(name, data)


def test_svm_round_trip(svm, tmp_path: Path) -> None:
    clf, groups = svm
    path = save_model(clf, tmp_path / "formation.fjm", {"test_f1": 0.5})
    loaded = load_model(path, expected_class=SVMClassifier)
    np.testing.assert_array_equal(loaded.decision_function(groups), clf.decision_function(groups))
    np.testing.assert_allclose(loaded.predict_proba(groups), clf.predict_proba(groups))
    meta = read_metadata(path)
    assert meta["format_version"] == FORMAT_VERSION and meta["kind"] == "sklearn"
    assert meta["metadata"] == {"test_f1": 0.5} and "scikit-learn" in meta["versions"]


def test_crf_round_trip_uses_crfsuite_file(crf, tmp_path: Path) -> None:
    model, X = crf
    path = save_model(model, tmp_path / "crf.fjm")
    with zipfile.ZipFile(path) as zf:
        assert sorted(zf.namelist()) == ["fjoin_model.json", "model.crfsuite"]
    loaded = load_model(path, expected_class=GroupOutlierCRF)
    assert loaded.get_params() == model.get_params()
    assert loaded.predict(X) == model.predict(X)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MissingModelError, match="does not exist; train one"):
        load_model(tmp_path / "nope.fjm")
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "nope.fjm")


def test_corrupt_files(svm, tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.fjm"
    garbage.write_bytes(b"certainly not a zip")
    with pytest.raises(ModelFileError, match="not a readable zip"):
        load_model(garbage)
    good = save_model(svm[0], tmp_path / "good.fjm")
    truncated = tmp_path / "truncated.fjm"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ModelFileError):
        load_model(truncated)
    broken = tmp_path / "broken.fjm"
    _rewrite(good, broken, payload=b"\x00" * 64)
    with pytest.raises(ModelFileError, match="corrupt model payload"):
        load_model(broken)
    no_header = tmp_path / "no_header.fjm"
    with zipfile.ZipFile(no_header, "w") as zf:
        zf.writestr("other.txt", "hi")
    with pytest.raises(ModelFileError, match="fjoin_model.json is missing"):
        load_model(no_header)


def test_format_and_version_checks(svm, tmp_path: Path) -> None:
    good = save_model(svm[0], tmp_path / "good.fjm")
    newer = tmp_path / "newer.fjm"
    _rewrite(good, newer, {"format_version": FORMAT_VERSION + 1})
    with pytest.raises(ModelFileError, match="newer than this fjoin reads"):
        load_model(newer)
    other = tmp_path / "other.fjm"
    _rewrite(good, other, {"format": "something-else"})
    with pytest.raises(ModelFileError, match="not a fjoin model file"):
        load_model(other)
    with pytest.raises(ModelFileError, match="expected a perception.crf.GroupOutlierCRF"):
        load_model(good, expected_class=GroupOutlierCRF)
    older_sklearn = tmp_path / "older.fjm"
    meta = read_metadata(good)
    _rewrite(good, older_sklearn, {"versions": {**meta["versions"], "scikit-learn": "0.1"}})
    with pytest.warns(UserWarning, match="scikit-learn 0.1"):
        load_model(older_sklearn)


def test_untrusted_types_are_refused(svm, tmp_path: Path) -> None:
    good = save_model(svm[0], tmp_path / "good.fjm")
    # A payload holding a type outside the allow-list (here a harmless one) is never loaded.
    evil = tmp_path / "evil.fjm"
    payload = sio.dumps({"model": LogisticRegression(), "fn": io.BytesIO})
    _rewrite(good, evil, payload=payload)
    with pytest.raises(ModelFileError, match="untrusted types"):
        load_model(evil)


def test_unfitted_crf_cannot_be_saved(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unfitted"):
        save_model(GroupOutlierCRF(), tmp_path / "x.fjm")


def test_geometric_crf_round_trip_keeps_its_orientation_model(tmp_path: Path) -> None:
    from _poses import oriented_poses
    from sklearn.frozen import FrozenEstimator

    from perception.features import OrientationRegressor, view_relative_yaw

    rng = np.random.default_rng(4)
    poses, ground, yaw = oriented_poses(200, rng)
    reg = FrozenEstimator(
        OrientationRegressor(hidden=(8,), max_iter=300).fit(poses, view_relative_yaw(yaw, ground))
    )
    frames = [group_outlier_frame(rng) for _ in range(30)]
    X = [f[0] for f in frames]
    crf = GroupOutlierCRF(feature_set="geometric", orientation=reg, max_iterations=10)
    crf.fit(X, [f[1] for f in frames])
    path = save_model(crf, tmp_path / "crf.fjm")
    with zipfile.ZipFile(path) as zf:
        assert "orientation.skops" in zf.namelist()
    loaded = load_model(path)
    assert loaded.predict(X) == crf.predict(X)
    assert read_metadata(path)["crf"]["orientation"] is True


def test_shipped_model_names() -> None:
    from perception.model_io import SHIPPED_MODELS, default_model_path

    assert default_model_path("crf").name == "crf.fjm"
    assert set(SHIPPED_MODELS) == {"orientation", "crf", "formation", "angle", "joint"}
    with pytest.raises(ValueError, match="unknown model"):
        default_model_path("nope")


def test_shipped_models_stay_under_5_mb_in_all() -> None:
    # The budget for models that ship in the package; every classifier's file holds
    # its own copy of the orientation network, so a wider network costs five times over.
    from perception.model_io import SHIPPED_MODELS, default_model_path

    paths = [default_model_path(name) for name in SHIPPED_MODELS]
    if not all(p.exists() for p in paths):
        pytest.skip("models not trained yet (fjoin train perception)")
    assert sum(p.stat().st_size for p in paths) < 5_000_000


@pytest.mark.parametrize("name", ["orientation", "crf", "formation", "angle", "joint"])
def test_shipped_models_load_and_predict(name: str) -> None:
    from perception.model_io import default_model_path, load_default

    if not default_model_path(name).exists():
        pytest.skip("models not trained yet (fjoin train perception)")
    model = load_default(name)
    kp = formation_view("triangle", -30.0, 3.0, np.random.default_rng(0))
    if name == "orientation":
        assert model.predict(kp).shape == (3,)
    elif name == "crf":
        assert len(model.predict([kp])[0]) == 3
    elif name == "angle":
        from perception.features import with_formations

        assert model.predict(with_formations([kp], ["triangle"]))[0] in range(-90, 91, 30)
    else:
        assert len(model.predict([kp])) == 1
