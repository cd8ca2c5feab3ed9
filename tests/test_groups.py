"""World-frame group detection: synthetic arrangements, the protocol, the evaluator, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from perception.group_metrics import (
    RecordingError,
    evaluate_frames,
    frame_scores,
    load_recording,
)
from perception.groups import (
    AFFINITY,
    FEATURE_NAMES,
    AffinityModel,
    GroupParams,
    GroupTracker,
    PersonFollower,
    correlation_clustering,
    default_affinity,
    detect,
    orientation_quantum,
    pair_features,
)
from train.groups_eval import gcff_labels, main

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "groups"


def facing_centre(center: tuple[float, float], angles_deg: list[float], radius: float):
    """People on a ring around ``center`` at ``angles_deg``, each facing the centre."""
    a = np.radians(angles_deg)
    xy = np.asarray(center) + radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    return xy, a + math.pi


def as_sets(groups: list[list[int]]) -> set[frozenset[int]]:
    return {frozenset(g) for g in groups}


def two_groups_side_by_side() -> tuple[np.ndarray, np.ndarray]:
    pair_xy, pair_th = facing_centre((0.0, 0.0), [0.0, 180.0], 0.6)
    tri_xy, tri_th = facing_centre((2.6, 0.0), [60.0, 180.0, 300.0], 0.7)
    return np.concatenate([pair_xy, tri_xy]), np.concatenate([pair_th, tri_th])


METHODS = pytest.mark.parametrize("method", ["affinity", "votes"])


@METHODS
def test_two_groups_side_by_side_are_told_apart(method):
    xy, theta = two_groups_side_by_side()
    det = detect(xy[:, 0], xy[:, 1], theta, method=method)
    assert as_sets(det.member_lists()) == {frozenset({0, 1}), frozenset({2, 3, 4})}
    assert det.singletons.size == 0
    centres = sorted(g.center[0] for g in det.groups)
    assert centres[0] == pytest.approx(0.0, abs=0.25)
    assert centres[1] == pytest.approx(2.6, abs=0.25)


@METHODS
def test_person_facing_away_from_a_nearby_group_is_a_singleton(method):
    xy, theta = facing_centre((0.0, 0.0), [90.0, 210.0, 330.0], 0.7)
    # 1.04 m from the o-space centre, just outside the ring, looking away from the group.
    xy = np.concatenate([xy, [[1.0, 0.3]]])
    theta = np.concatenate([theta, [0.0]])
    det = detect(xy[:, 0], xy[:, 1], theta, method=method)
    assert as_sets(det.member_lists()) == {frozenset({0, 1, 2})}
    assert det.singletons.tolist() == [3]
    # Turned towards the group, the same person joins it.
    theta[3] = math.atan2(-0.3, -1.0)
    joined = detect(xy[:, 0], xy[:, 1], theta, method=method)
    assert as_sets(joined.member_lists()) == {frozenset({0, 1, 2, 3})}


def quantise(theta: np.ndarray) -> np.ndarray:
    q = math.pi / 2
    return np.arctan2(np.sin(q * np.round(theta / q)), np.cos(q * np.round(theta / q)))


@METHODS
def test_orientations_quantised_to_four_directions(method):
    # True facings point at each o-space centre; recorded ones are rounded to 0/90/180/270 deg,
    # up to 45 deg off, as in CoffeeBreak.
    tri_xy, tri_th = facing_centre((0.0, 0.0), [200.0, 340.0, 95.0], 0.65)
    pair_xy, pair_th = facing_centre((3.2, 0.5), [130.0, 320.0], 0.55)
    lone_xy, lone_th = np.array([[1.6, -1.8]]), np.array([math.radians(-100.0)])
    xy = np.concatenate([tri_xy, pair_xy, lone_xy])
    theta = quantise(np.concatenate([tri_th, pair_th, lone_th]))
    assert orientation_quantum(theta) == pytest.approx(math.pi / 2)
    det = detect(xy[:, 0], xy[:, 1], theta, method=method)
    assert det.quantum == pytest.approx(math.pi / 2)
    assert as_sets(det.member_lists()) == {frozenset({0, 1, 2}), frozenset({3, 4})}
    assert det.singletons.tolist() == [5]


def test_orientation_quantum_needs_a_lattice():
    assert orientation_quantum(np.array([0.0, math.pi / 4, -3 * math.pi / 4])) == pytest.approx(
        math.pi / 4
    )
    assert orientation_quantum(np.array([0.1, 1.0, 2.0])) == 0.0
    assert orientation_quantum(np.array([math.pi / 2])) == 0.0  # one angle proves nothing


@METHODS
def test_data_units_are_explicit(method):
    xy, theta = two_groups_side_by_side()
    metres = detect(xy[:, 0], xy[:, 1], theta, method=method)
    cm = detect(100 * xy[:, 0], 100 * xy[:, 1], theta, metres_per_unit=0.01, method=method)
    assert as_sets(cm.member_lists()) == as_sets(metres.member_lists())
    for a, b in zip(metres.groups, cm.groups):
        np.testing.assert_allclose(100 * a.center, b.center, atol=1e-6)
        assert 100 * a.radius == pytest.approx(b.radius)
    # Centimetres read as metres: everyone is 100 times too far apart to converse.
    assert detect(100 * xy[:, 0], 100 * xy[:, 1], theta, method=method).groups == []


@METHODS
def test_tracker_follows_people_with_and_without_ids(method):
    xy, theta = two_groups_side_by_side()
    rng = np.random.default_rng(3)
    with_ids, without = GroupTracker(method=method), GroupTracker(method=method)
    ids = np.array([10, 11, 20, 21, 22])
    for _ in range(5):
        moved = xy + rng.normal(0.0, 0.02, xy.shape)
        order = rng.permutation(len(xy))  # people arrive in any order
        a = with_ids.update(moved[order, 0], moved[order, 1], theta[order], ids[order])
        b = without.update(moved[order, 0], moved[order, 1], theta[order])
        expected = {frozenset({10, 11}), frozenset({20, 21, 22})}
        assert as_sets(a.member_lists(ids[order])) == expected
        assert as_sets(b.member_lists(ids[order])) == expected
    assert with_ids.n_frames == 5
    with_ids.reset()
    assert with_ids.n_frames == 0


@pytest.mark.parametrize(
    "method, ring, turn_deg",
    [("votes", 0.7, 110.0), ("affinity", 0.9, 150.0)],
)
def test_tracker_rides_out_a_brief_head_turn(method, ring, turn_deg):
    xy, theta = facing_centre((0.0, 0.0), [0.0, 120.0, 240.0], ring)
    # Settings of the vote model's temporal smoothing (the affinity model has its own).
    params = GroupParams(keep_discount=0.9, stick_bonus=0.9, facing_memory=0.8)
    tracker = GroupTracker(params, method=method)
    for _ in range(4):
        tracker.update(xy[:, 0], xy[:, 1], theta, ids=[1, 2, 3])
    turned = theta.copy()
    turned[0] += math.radians(turn_deg)  # glances far to the side for one frame
    single = detect(xy[:, 0], xy[:, 1], turned, params, method=method)
    smoothed = tracker.update(xy[:, 0], xy[:, 1], turned, ids=[1, 2, 3])
    assert frozenset({0, 1, 2}) not in as_sets(single.member_lists())
    assert as_sets(smoothed.member_lists()) == {frozenset({0, 1, 2})}


def test_bad_detector_input_is_named():
    with pytest.raises(ValueError, match="equal lengths"):
        detect(np.zeros(3), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        detect(np.array([0.0, np.nan]), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="metres_per_unit"):
        detect(np.zeros(2), np.zeros(2), np.zeros(2), metres_per_unit=0.0)
    with pytest.raises(ValueError, match="stride_min"):
        GroupParams(stride_min=1.0, stride_max=0.5)
    with pytest.raises(ValueError, match="unique"):
        GroupTracker().update(np.zeros(2), np.ones(2), np.zeros(2), ids=[4, 4])
    empty = detect(np.zeros(0), np.zeros(0), np.zeros(0))
    assert empty.groups == [] and empty.singletons.size == 0


# -- the standard protocol ------------------------------------------------------------------
def test_protocol_matching_and_counts():
    truth = [[1, 2, 3], [4, 5]]
    # {1, 2} covers 2/3 of {1, 2, 3}: a match at T = 2/3, not at T = 1.
    loose = frame_scores(truth, [[1, 2], [4, 5], [6, 7]], 2 / 3)
    assert (loose.tp, loose.fp, loose.fn) == (2, 1, 0)
    assert loose.precision == pytest.approx(2 / 3) and loose.recall == 1.0
    strict = frame_scores(truth, [[1, 2], [4, 5], [6, 7]], 1.0)
    assert (strict.tp, strict.fp, strict.fn) == (1, 2, 1)
    # Singletons are dropped on both sides; nothing left on either side counts as perfect.
    empty = frame_scores([[9]], [[8]], 1.0)
    assert (empty.precision, empty.recall) == (1.0, 1.0)
    missed = frame_scores([[1, 2]], [], 1.0)
    assert (missed.precision, missed.recall) == (0.0, 0.0)


def test_protocol_averages_frames_then_takes_f1():
    truths = [[[1, 2]], [[1, 2]], []]
    detections = [[[1, 2]], [[1, 3]], []]
    res = evaluate_frames(truths, detections)["T1"]
    assert res.precision == pytest.approx(2 / 3) and res.recall == pytest.approx(2 / 3)
    assert res.f1 == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="frames"):
        evaluate_frames(truths, detections[:2])


# -- schema errors and the evaluator ------------------------------------------------------------
def write_sequence(path: Path, frames: list[dict]) -> Path:
    path.write_text(
        json.dumps(
            {
                "dataset": "Tiny",
                "sequence": "Tiny",
                "units": "cm",
                "fov": None,
                "n_frames": len(frames),
                "frames": frames,
            }
        )
    )
    return path


def good_frame(index: int) -> dict:
    return {
        "index": index,
        "timestamp": index,
        "persons": [
            {"id": 1, "x": 0.0, "y": 0.0, "theta": 0.0},
            {"id": 2, "x": 120.0, "y": 0.0, "theta": math.pi},
            {"id": 3, "x": 400.0, "y": 400.0, "theta": 1.0},
        ],
        "groups": [[1, 2]],
        "singletons": [3],
        "gt_ids_not_observed": [],
    }


def test_schema_violation_names_file_and_frame(tmp_path, capsys):
    bad = good_frame(1)
    del bad["persons"][1]["theta"]
    path = write_sequence(tmp_path / "broken.json", [good_frame(0), bad])
    with pytest.raises(RecordingError) as err:
        load_recording(path)
    assert str(path) in str(err.value) and "frame 1" in str(err.value)
    assert "theta" in str(err.value)
    assert main([str(path), "--json"]) == 2
    message = capsys.readouterr().err
    assert "broken.json" in message and "frame 1" in message


@pytest.mark.parametrize(
    "mutate, problem",
    [
        (lambda f: f.update(groups=[[1, 99]]), "neither persons"),
        (lambda f: f.update(groups=[[1]]), "fewer than 2"),
        (lambda f: f["persons"][0].update(x="left"), "finite number"),
        (lambda f: f.update(persons=f["persons"] + [dict(f["persons"][0])]), "duplicate"),
    ],
)
def test_schema_violations_are_explained(tmp_path, mutate, problem):
    frame = good_frame(0)
    mutate(frame)
    path = write_sequence(tmp_path / "seq.json", [frame])
    with pytest.raises(RecordingError, match=problem) as err:
        load_recording(path)
    assert "frame 0" in str(err.value)


def test_evaluator_on_a_small_file(tmp_path, capsys):
    path = write_sequence(tmp_path / "tiny.json", [good_frame(0), good_frame(1)])
    assert main([str(tmp_path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    tiny = report["datasets"]["Tiny"]
    assert tiny["T2/3"]["f1"] == 1.0 and tiny["T1"]["f1"] == 1.0
    assert tiny["n_frames"] == 2
    assert "tuned_on" in tiny and tiny["tuned_on"][0]["tuned_on"]
    assert main([str(path), "--param", "no_such=1"]) == 2


@pytest.mark.skipif(not (DATA / "Synth").is_dir(), reason="shared recorded data not present")
def test_regression_on_synth(capsys):
    assert main([str(DATA / "Synth"), "--json"]) == 0
    out = capsys.readouterr().out
    report = json.loads(out)  # exactly one JSON object on stdout
    synth = report["datasets"]["Synth"]
    assert synth["n_frames"] == 100
    assert synth["gcff"] == {"T2/3": 0.97, "T1": 0.91}
    # Floors a little under the measured cross-validated figures (docs/groups.md: 1.00 / 0.98),
    # still above GCFF's in-sample 0.97 / 0.91.
    assert synth["T2/3"]["f1"] >= 0.97
    assert synth["T1"]["f1"] > 0.91
    assert all("Synth" in " ".join(f["tuned_on"]) for f in synth["tuned_on"])
    reported = [set(f["reported"]) for f in synth["tuned_on"]]
    tuned = [set(f["tuned_on"]) for f in synth["tuned_on"]]
    assert not (reported[0] & tuned[0]) and not (reported[1] & tuned[1])


@pytest.mark.skipif(not (DATA / "Synth").is_dir(), reason="shared recorded data not present")
def test_gcff_reimplementation_reproduces_the_published_rerun(capsys):
    # GCFF with Synth's released settings must give the README's figures: this checks the
    # protocol implementation against the figures the field reports.
    assert main([str(DATA / "Synth"), "--method", "gcff", "--json"]) == 0
    synth = json.loads(capsys.readouterr().out)["datasets"]["Synth"]
    assert synth["T2/3"]["f1"] == pytest.approx(0.97, abs=0.005)
    assert synth["T1"]["f1"] == pytest.approx(0.91, abs=0.005)
    assert "(in-sample)" in synth["tuned_on"][0]["tuned_on"]


def test_gcff_labels_pair_people_whose_votes_meet():
    # Two people 1 m apart facing each other, one far away facing elsewhere (cm units).
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [600.0, 600.0]])
    labels = gcff_labels(xy, np.array([0.0, math.pi, 1.0]), stride=50.0, mdl=5000.0)
    assert labels[0] == labels[1] != labels[2]


def test_stored_models_say_what_they_were_fitted_on():
    default = default_affinity()
    assert len(default.coef) == len(FEATURE_NAMES)
    assert {label.split("/")[0] for label in default.tuned_on} == {
        "CocktailParty",
        "CoffeeBreak",
        "Synth",
    }
    for name, folds in AFFINITY["cv"].items():
        first = AffinityModel.from_dict(folds["first"])
        second = AffinityModel.from_dict(folds["second"])
        assert set(first.tuned_on).isdisjoint(second.tuned_on)
        assert all(label.startswith(name + "/") for label in first.tuned_on)
        for model in (first, second):
            # The other datasets may help a cv fit, its own dataset never does.
            assert model.auxiliary
            assert not any(label.startswith(name + "/") for label in model.auxiliary)
    for name, entry in AFFINITY["lodo"].items():
        assert not any(label.startswith(name + "/") for label in entry["tuned_on"])
        assert not any(label.startswith(name + "/") for label in entry.get("auxiliary", []))
    with pytest.raises(ValueError, match="one per FEATURE_NAMES"):
        AffinityModel(
            mean=(0.0,),
            scale=(1.0,),
            coef=(1.0,),
            intercept=0.0,
            member_mean=default.member_mean,
            member_scale=default.member_scale,
            member_coef=default.member_coef,
            member_intercept=0.0,
        )
    with pytest.raises(ValueError, match="one per MEMBER_FEATURE_NAMES"):
        AffinityModel(**{**default.as_dict(), "member_coef": (1.0,)})


def test_correlation_clustering_keeps_positive_pairs_together():
    # 0-1-2 attract each other, 3 is repelled by everyone: {0, 1, 2} and {3}.
    i, j = np.triu_indices(4, 1)
    w = np.array([2.0, 1.5, -3.0, 1.0, -3.0, -3.0])
    labels = correlation_clustering(4, i, j, w)
    assert labels[0] == labels[1] == labels[2] != labels[3]
    # A weak link does not outweigh two strong repulsions.
    w = np.array([0.5, -2.0, -2.0, 0.5, -2.0, -2.0])
    labels = correlation_clustering(4, i, j, w)
    assert len(set(labels.tolist())) == 4 or labels[0] == labels[1]


def test_pair_features_are_rotation_invariant():
    xy, theta = two_groups_side_by_side()
    # Break the exact ties of the symmetric layout (nearest-neighbour ranks).
    xy = xy + np.random.default_rng(0).normal(0.0, 0.01, xy.shape)
    _, _, f = pair_features(xy, theta, 0.0)
    turn = 0.7
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    _, _, g = pair_features(xy @ rot.T + 3.0, theta + turn, 0.0)
    assert f.shape == (10, len(FEATURE_NAMES))
    np.testing.assert_allclose(f, g, atol=1e-9)


def test_person_follower_smooths_facing_and_forgets_jumps():
    follower = PersonFollower(facing_memory=0.5, match_gate=0.6)
    xy = np.array([[0.0, 0.0], [2.0, 0.0]])
    follower.step(xy, np.array([0.0, 0.0]), ids=np.array([1, 2]))
    mapping, slow = follower.step(xy, np.array([math.pi / 2, math.pi / 2]), ids=np.array([1, 2]))
    assert mapping.tolist() == [0, 1]
    assert slow[0] == pytest.approx(math.pi / 4)  # halfway between the two facings
    jumped = xy + np.array([[0.0, 0.0], [3.0, 0.0]])
    mapping, slow = follower.step(jumped, np.array([math.pi, math.pi]), ids=np.array([1, 2]))
    assert mapping.tolist() == [0, -1]
    assert slow[1] == pytest.approx(math.pi)  # the jumper starts afresh
