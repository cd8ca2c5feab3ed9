"""Dataset generation: labels, balance, split, determinism across workers, the file format."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from fjoin_env.formations import PAPER_FORMATIONS
from train import datasets as D


@pytest.fixture(scope="module")
def formation_arrays() -> dict[str, np.ndarray]:
    return D.generate("formation", 56, seed=3, workers=1, progress=False)


def test_formation_set_is_balanced_and_labelled(formation_arrays: dict[str, np.ndarray]) -> None:
    a = formation_arrays
    assert len(a["formation"]) == 56
    counts = np.bincount(a["formation"], minlength=4)
    assert counts.tolist() == [14, 14, 14, 14]  # 7 angles x 2 per formation
    f2f = a["formation"] == PAPER_FORMATIONS.index("face-to-face")
    assert 90 not in a["angle_bin"][f2f]  # face-to-face folds +90 onto -90
    assert np.all(np.abs(a["angle_deg"]) <= 90.0)
    assert np.all((a["distance_m"] >= 2.0) & (a["distance_m"] <= 5.0))
    assert np.all(a["in_group"][a["track_id"] >= 0] == 1)  # no outliers in this set
    assert a["frame_start"][-1] == len(a["keypoints"]) == len(a["track_id"])
    assert 0.18 <= a["split"].mean() <= 0.25  # 80/20


def test_same_frames_with_any_number_of_workers(formation_arrays: dict[str, np.ndarray]) -> None:
    two = D.generate("formation", 56, seed=3, workers=2, progress=False)
    for key in ("keypoints", "track_id", "formation", "angle_deg", "split"):
        np.testing.assert_array_equal(formation_arrays[key], two[key])


def test_group_set_has_outliers_in_view() -> None:
    a = D.generate("group", 20, seed=0, workers=1, progress=False)
    per_frame = np.diff(a["frame_start"])
    assert per_frame.mean() > 2.5
    assert (a["in_group"] == 0).sum() >= 15  # outliers are seen, not just placed
    assert a["hard_outlier"].any()
    assert np.all(a["n_outliers"] >= 1)


def test_pose_set_is_all_training_people_of_its_own_stream() -> None:
    a = D.generate("pose", 20, seed=0, workers=1, progress=False)
    assert np.all(a["split"] == 0)  # the yaw network's alone: nothing in it is a test frame
    assert np.all(a["n_outliers"] >= 1) and (a["in_group"] == 0).sum() >= 15
    settings = json.loads(str(a["meta_json"]))["settings"]
    assert settings == json.loads(json.dumps(dataclasses.asdict(D.TRAIN_SETTINGS)))
    # Its own seed stream: not the group set's frames under another name.
    group = D.generate("group", 20, seed=0, workers=1, progress=False)
    assert not np.array_equal(a["distance_m"], group["distance_m"])
    assert D.frame_counts(470)["pose"] == 666  # scales with the others


def test_shifted_set_differs_where_documented() -> None:
    a = D.generate("formation_shifted", 28, seed=0, workers=1, progress=False)
    assert np.all(a["split"] == 1)
    assert np.all((a["distance_m"] >= 1.5) & (a["distance_m"] <= 6.0))
    train_heights = [s.height for s in D.subjects(D.TRAIN_SETTINGS)]
    shifted_heights = [s.height for s in D.subjects(D.SHIFTED_SETTINGS)]
    assert min(train_heights) >= 1.58 and max(train_heights) <= 1.87
    assert all(h <= 1.56 or h >= 1.89 for h in shifted_heights)
    assert len(set(train_heights)) >= 4  # at least four distinct subjects


def test_file_round_trip_and_schema_checks(formation_arrays, tmp_path: Path) -> None:
    path = D.save(formation_arrays, tmp_path / "f.npz")
    data = D.load(path)
    assert data.meta["schema"] == D.SCHEMA and data.meta["schema_version"] == D.SCHEMA_VERSION
    assert set(D._FIELDS) <= set(data.meta["fields"])
    groups = data.member_groups(data.indices("train"))
    assert all(g.shape[1:] == (17, 3) for g in groups)
    X, y = data.sequences(data.indices("test"))
    assert [len(s) for s in X] == [len(t) for t in y]
    assert data.summary()["frames"] == 56
    bad = dict(formation_arrays)
    meta = json.loads(str(bad["meta_json"]))
    meta["schema_version"] = 99
    bad["meta_json"] = np.array(json.dumps(meta))
    D.save(bad, tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="schema version 99"):
        D.load(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError, match="python -m train.datasets"):
        D.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a readable dataset"):
        D.load(tmp_path / "junk.npz")


def test_cache_names_carry_what_defines_the_data(tmp_path: Path) -> None:
    path = D.dataset_path(tmp_path, "group", 2000, 0)
    fp = D.generator_fingerprint()
    assert len(fp) == 8 and path.name == f"group_n2000_s0_v{D.SCHEMA_VERSION}_{fp}.npz"
    assert D.generator_fingerprint() == fp  # stable


def test_bad_requests_are_named() -> None:
    with pytest.raises(ValueError, match="unknown dataset kind"):
        D.generate("faces", 100)
    with pytest.raises(ValueError, match="at least 56 frames"):
        D.generate("formation", 10)
    assert D.frame_counts(None) == D.DEFAULT_FRAMES
    assert D.frame_counts(470)["group"] == 200


def test_per_pose_ground_truth(formation_arrays) -> None:
    data = D.Dataset(json.loads(str(formation_arrays["meta_json"])), dict(formation_arrays))
    truth = data.pose_truth(data.indices(None))
    n = len(truth["keypoints"])
    assert n == int((formation_arrays["track_id"] >= 0).sum())
    assert truth["ground_xy"].shape == (n, 2) and np.isfinite(truth["ground_xy"]).all()
    # people stand ahead of the camera, 1-7 m away
    dist = np.hypot(*truth["ground_xy"].T)
    assert np.all(truth["ground_xy"][:, 0] > 0.5) and np.all((dist > 1.0) & (dist < 7.0))
    assert np.all(np.abs(truth["body_yaw"]) <= np.pi + 1e-6)


@pytest.mark.slow
def test_train_perception_end_to_end_with_tiny_counts(tmp_path: Path, capsys) -> None:
    from train import perception_train

    argv = ["--n-frames", "168", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "out"),
            "--models", str(tmp_path / "models"), "--workers", "1", "--json"]  # fmt: skip
    assert perception_train.main(argv) == 0
    report = json.loads(capsys.readouterr().out)  # exactly one JSON object on stdout
    for key in perception_train.HEADLINE_KEYS:
        assert 0.0 <= report[key] <= 1.0 and 0.0 <= report["shifted"][key] <= 1.0
    assert sorted(p.name for p in (tmp_path / "models").iterdir()) == [
        "angle.fjm", "crf.fjm", "formation.fjm", "joint.fjm", "orientation.fjm",
    ]  # fmt: skip
    assert any(p.endswith("confusion_test_joint.png") for p in report["figures"])
    assert (tmp_path / "out" / "report.json").exists()


def test_a_training_plant_hides_part_of_a_member_and_all_of_nobody() -> None:
    # Each frame's occluder rendered and left out: behind a plant, every member keeps a good
    # part of their silhouette, and the plant hides some of someone (partial occlusion, as the
    # training sets promise; before, a plant near the camera could hide a member whole).
    import dataclasses

    from fjoin_env.camera import EgoCamera
    from fjoin_env.config import default_config

    camera = EgoCamera(default_config()["camera"])
    pool = D.subjects(D.TRAIN_SETTINGS)

    def silhouettes(scene: object, pose: np.ndarray, members: np.ndarray) -> np.ndarray:
        frame = camera.render(scene, pose, 0.0, np.random.default_rng(0))
        instance = {int(p): k + 1 for k, p in enumerate(frame.person_ids)}
        return np.array([(frame.instances == instance.get(int(m), -1)).sum() for m in members])

    kept, plants, hid_some = [], 0, 0
    for index in range(300):
        builder = D._Builder("formation", index, 5, pool)
        scene, pose, info = builder.build()
        if not info["occluder"] or builder.obstacles[0].kind != "plant":
            continue  # the occluder is placed before the background clutter
        plant = builder.obstacles[0]
        bare = dataclasses.replace(scene, obstacles=[o for o in scene.obstacles if o is not plant])
        members = scene.groups[0].members
        behind, free = silhouettes(scene, pose, members), silhouettes(bare, pose, members)
        kept.extend((behind[free > 0] / free[free > 0]).tolist())
        plants += 1
        hid_some += bool((behind < 0.95 * free).any())
    assert plants >= 30
    assert hid_some >= 0.5 * plants
    assert min(kept) >= 0.15  # with a member in front, the plant may take the side left


def test_occluders_are_partial_in_training_and_may_be_full_when_shifted() -> None:
    assert not D.TRAIN_SETTINGS.full_occlusion and D.SHIFTED_SETTINGS.full_occlusion
    assert D.SHIFTED_SETTINGS.occluder_probability > D.TRAIN_SETTINGS.occluder_probability
    assert D.SHIFTED_SETTINGS.noise_gain == 2.0
