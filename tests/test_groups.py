"""World-frame group detection: synthetic arrangements, the protocol, the evaluator, bad input."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fjoin_env.config import default_config, merge_config
from fjoin_env.recorded import ospace_center
from fjoin_env.scene import build_scene
from perception.group_metrics import (
    RecordingError,
    evaluate_frames,
    frame_scores,
    load_recording,
    metres_per_unit,
)
from perception.groups import (
    AFFINITY,
    FEATURE_NAMES,
    MEMBER_ITERATIONS,
    AffinityModel,
    GroupParams,
    GroupTracker,
    PersonFollower,
    _Frame,
    _greedy_clustering,
    correlation_clustering,
    default_affinity,
    detect,
    member_features,
    orientation_quantum,
    ospace_centers,
    pair_features,
)
from train.groups_eval import (
    OPTION_GRID,
    FitOptions,
    Split,
    _weighted_logistic,
    frame_samples,
    gcff_labels,
    inner_halves,
    main,
    run_splits,
    select_options,
    stream_groups,
    tracker_factory,
)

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


def test_a_blocked_centre_costs_a_finite_1e12():
    # The vote model's cost of a person at a centre someone blocks is the finite 1e12 it
    # documents, not inf (a 0-d inf of the same name further down the module replaced it):
    # summed over a group's members, as _Frame.fit ranks its seeds, a centre blocked for one
    # member must still beat one blocked for two.
    xy = np.array([[0.0, 0.0], [0.4, 0.0], [0.8, 0.0]])  # in a row, all facing +x
    frame = _Frame(xy, np.zeros(3), GroupParams(), 0.0)
    centres = np.array([[0.6, 0.05, 0.7], [1.5, 0.0, 0.7]])
    blocked = frame._terms(centres)[3]
    assert blocked.sum(axis=0).tolist() == [1, 2]
    cost = frame.cost(centres)
    assert np.all(cost[blocked] == 1e12)
    summed = cost.sum(axis=0)
    assert summed[0] < summed[1]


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
def write_sequence(
    path: Path, frames: list[dict], dataset: str = "Tiny", sequence: str = "Tiny"
) -> Path:
    path.write_text(
        json.dumps(
            {
                "dataset": dataset,
                "sequence": sequence,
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


def test_gcff_reference_only_on_the_frames_it_covers(tmp_path, capsys):
    # Two frames named as CoffeeBreak's Seq1 are not the 119 frames GCFF's figures pool.
    write_sequence(tmp_path / "seq1.json", [good_frame(0), good_frame(1)], "CoffeeBreak", "Seq1")
    assert main([str(tmp_path), "--json"]) == 0
    coffee = json.loads(capsys.readouterr().out)["datasets"]["CoffeeBreak"]
    assert "gcff" not in coffee and "beats_gcff" not in coffee
    assert "Seq1, Seq2 whole" in coffee["gcff_note"]
    assert main([str(tmp_path)]) == 0
    assert "--method gcff" in capsys.readouterr().out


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
    # The other datasets may help the regressions; Synth itself never appears among them.
    assert all(not any(a.startswith("Synth/") for a in f["auxiliary"]) for f in synth["tuned_on"])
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


# -- the fast detector against a plain reference --------------------------------------------
# perception.groups computes everything with few numpy operations for speed (complex numbers,
# batched groups, one pass for merges). The reference below is the specification written
# plainly, pair by pair and person by person; the fast code must give the same features and
# groups on every recorded frame and on simulated scenes.
def angle_to(vec: np.ndarray, facing: np.ndarray, dead: float) -> float:
    """Angle between a vector and a unit facing beyond the dead zone (a zero vector: faced)."""
    cross = facing[0] * vec[1] - facing[1] * vec[0]
    return max(abs(math.atan2(cross, float(facing @ vec))) - dead, 0.0)


def reference_facing_part(xy, i, j, f, dead):
    """The facing-dependent features of pair (i, j) with facings ``f`` (unit vectors)."""
    d = xy[j] - xy[i]
    e_i, e_j = angle_to(d, f[i], dead), angle_to(-d, f[j], dead)
    gaps = [math.hypot(*(xy[i] + s * f[i] - xy[j] - s * f[j])) for s in (0.3, 0.6, 0.9)]
    best, radius = math.inf, 0.0
    votes = [0.5 * (xy[i] + s * f[i] + xy[j] + s * f[j]) for s in (0.3, 0.6, 0.9)]
    for c in [votes[0], 0.5 * (xy[i] + xy[j]), votes[1], votes[2]]:
        worse = max(angle_to(c - xy[i], f[i], dead), angle_to(c - xy[j], f[j], dead))
        if worse < best:
            best, radius = worse, math.hypot(*(c - xy[i]))
    part = [min(e_i, e_j), max(e_i, e_j), math.cos(e_i) + math.cos(e_j), *gaps, min(gaps)]
    return part + [float(f[i] @ f[j]), best, radius], e_i + e_j


def reference_pair_features(xy, theta, quantum, theta_slow=None):
    n, dead = len(xy), quantum / 2.0
    face = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    slow = face if theta_slow is None else np.stack([np.cos(theta_slow), np.sin(theta_slow)], 1)
    rows = []
    for i, j in zip(*np.triu_indices(n, 1)):
        d = xy[j] - xy[i]
        dist = math.hypot(*d)
        now, err_sum = reference_facing_part(xy, i, j, face, dead)
        later, _ = reference_facing_part(xy, i, j, slow, dead)
        blocker = 2.0
        for k in range(n):
            w = xy[k] - xy[i]
            if k not in (i, j) and 0.0 < float(w @ d) / dist**2 < 1.0:
                blocker = min(blocker, abs(d[0] * w[1] - d[1] * w[0]) / dist)
        near = np.hypot(*(xy - xy[i]).T) < 1.5
        near &= np.hypot(*(xy - xy[j]).T) < 1.5
        common = int(near.sum()) - int(near[i]) - int(near[j])
        base = [dist, dist**2, *now[:7], blocker, float(quantum > 0), *now[7:], common]
        rows.append(base + later + [dist * err_sum])
    return np.array(rows).reshape(-1, len(FEATURE_NAMES))


def reference_member_features(xy, theta, theta_slow, dead, center, members, logits):
    face = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    slow = np.stack([np.cos(theta_slow), np.sin(theta_slow)], axis=1)
    r = np.hypot(*(center - xy).T)
    ring = r[members].mean()
    out = []
    for a in range(len(xy)):
        v = center - xy[a]
        e, es = angle_to(v, face[a], dead), angle_to(v, slow[a], dead)
        others = [m for m in members if m != a]
        blocker = 2.0
        for k in range(len(xy)):
            w = xy[k] - xy[a]
            if k != a and r[k] < r[a] - 1e-9 and 0.0 < float(w @ v) < r[a] * (r[a] - 1e-9):
                blocker = min(blocker, abs(v[0] * w[1] - v[1] * w[0]) / r[a])
        pair = [logits[a, m] for m in others]
        row = [r[a], r[a] - ring, abs(r[a] - ring), e, es, min(e, es), e * r[a]]
        out.append(row + [np.mean(pair), min(pair), len(others), blocker])
    return np.array(out)


def set_partitions(items):
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for p in set_partitions(rest):
        yield [[first], *p]
        for k in range(len(p)):
            yield p[:k] + [[first, *p[k]]] + p[k + 1 :]


def reference_clusters(weights):
    """Each component of the positive-weight graph: its best partition (fewest clusters
    first), by brute force up to 8 people, else the module's greedy search."""
    n = len(weights)
    seen, clusters = set(), []
    for start in range(n):
        if start in seen:
            continue
        component, stack = [], [start]
        seen.add(start)
        while stack:
            a = stack.pop()
            component.append(a)
            for b in range(n):
                if b not in seen and weights[a, b] > 0:
                    seen.add(b)
                    stack.append(b)
        component.sort()
        if len(component) > 8:
            sub = _greedy_clustering(weights[np.ix_(component, component)].tolist())
            blocks: dict[int, list[int]] = {}
            for local, a in enumerate(component):
                blocks.setdefault(sub[local], []).append(a)
            clusters += list(blocks.values())
            continue

        def value(p):
            return sum(weights[a, b] for block in p for a in block for b in block if a < b)

        best = max(set_partitions(component), key=lambda p: (value(p), -len(p)))
        clusters += [sorted(block) for block in best]
    return clusters


def reference_detect(xy, theta, model, theta_slow=None):
    """Groups (sorted member lists, by first member), centres and radii, plainly."""
    n = len(xy)
    quantum, dead = orientation_quantum(theta), orientation_quantum(theta) / 2.0
    slow = theta if theta_slow is None else theta_slow
    logits = np.zeros((n, n))
    if n >= 2:
        i, j = np.triu_indices(n, 1)
        w = model.logits(reference_pair_features(xy, theta, quantum, theta_slow), quantum > 0)
        logits[i, j] = logits[j, i] = w
    biased = logits + model.bias
    np.fill_diagonal(biased, 0.0)
    groups = sorted([c for c in reference_clusters(biased) if len(c) >= 2])

    def scores(group):
        center = ospace_center(xy[group], theta[group])
        f = reference_member_features(xy, theta, slow, dead, center, group, logits)
        return model.member_logits(f, dead > 0)

    for _ in range(MEMBER_ITERATIONS):
        if not groups:
            break
        table = np.array([scores(g) for g in groups])
        best, joined = table.argmax(axis=0), table.max(axis=0) > model.member_threshold
        new = [[a for a in range(n) if best[a] == k and joined[a]] for k in range(len(groups))]
        new = sorted([g for g in new if len(g) >= 2])
        if new == groups:
            break
        groups = new
    while len(groups) >= 2:
        own = [scores(g)[g].sum() for g in groups]
        best_gain, best_pair = -math.inf, None
        for a, b in zip(*np.triu_indices(len(groups), 1)):
            union = sorted(groups[a] + groups[b])
            s = scores(union)[union]
            gain = s.sum() - own[a] - own[b] if np.all(s > model.member_threshold) else -math.inf
            if gain > best_gain:
                best_gain, best_pair = gain, (a, b, union)
        if not best_gain > 0:
            break
        a, b, union = best_pair
        groups = sorted([g for k, g in enumerate(groups) if k not in (a, b)] + [union])
    centers = [ospace_center(xy[g], theta[g]) for g in groups]
    radii = [float(np.mean(np.hypot(*(xy[g] - c).T))) for g, c in zip(groups, centers)]
    return groups, centers, radii


def recorded_frames(step: int = 1):
    frames = []
    for path in sorted(DATA.rglob("*.json")):
        rec = load_recording(path)
        unit = metres_per_unit(rec.units)
        frames += [(fr.xy * unit, fr.theta) for fr in rec.frames[::step]]
    return frames


def simulated_scenes(count: int, noise_deg: float = 8.0, seed: int = 0):
    """Seeded generated scenes (one to three groups, outliers, no clutter) with orientation
    noise: positions, noisy facings, the generated groups."""
    config = merge_config(
        default_config(),
        {"scene": {"n_groups": [1, 3], "clutter": [0, 0]}, "room": {"size": [12.0, 12.0]}},
    )
    scenes = []
    for k in range(count):
        rng = np.random.default_rng(seed + k)
        scene = build_scene(config, rng)
        yaw = scene.body_yaw + rng.normal(0.0, math.radians(noise_deg), scene.n_people)
        scenes.append((scene.positions, yaw, [sorted(map(int, g.members)) for g in scene.groups]))
    return scenes


def assert_same_as_reference(xy, theta, model):
    fast = detect(xy[:, 0], xy[:, 1], theta, affinity=model)
    groups, centers, radii = reference_detect(xy, theta, model)
    assert fast.member_lists() == groups
    for g, c, r in zip(fast.groups, centers, radii):
        np.testing.assert_allclose(g.center, c, atol=1e-9)
        assert g.radius == pytest.approx(r, abs=1e-9)
    assert sorted(fast.singletons.tolist()) == sorted(
        set(range(len(xy))) - {m for g in groups for m in g}
    )


def test_pair_and_member_features_match_the_reference():
    rng = np.random.default_rng(5)
    frames = recorded_frames(step=25) if DATA.is_dir() else []
    frames += [(xy, th) for xy, th, _ in simulated_scenes(20)]
    for xy, theta in frames:
        q = orientation_quantum(theta)
        slow = theta + rng.normal(0.0, 0.4, len(theta))
        for theta_slow in (None, slow):
            _, _, fast = pair_features(xy, theta, q, theta_slow)
            np.testing.assert_allclose(
                fast, reference_pair_features(xy, theta, q, theta_slow), atol=1e-9
            )
        members = sorted(rng.choice(len(xy), size=min(3, len(xy)), replace=False).tolist())
        center = ospace_center(xy[members], theta[members])
        logits = rng.normal(size=(len(xy), len(xy)))
        logits = logits + logits.T
        facing = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        slow_facing = np.stack([np.cos(slow), np.sin(slow)], axis=1)
        mask = np.zeros((1, len(xy)), dtype=bool)
        mask[0, members] = True
        centers, _ = ospace_centers(xy, facing, mask)
        np.testing.assert_allclose(centers[0], center, atol=1e-12)
        fast_m = member_features(xy, facing, slow_facing, q / 2, centers, mask, logits)[0]
        slow_ref = reference_member_features(xy, theta, slow, q / 2, center, members, logits)
        np.testing.assert_allclose(fast_m, slow_ref, atol=1e-9)


@pytest.mark.skipif(not DATA.is_dir(), reason="shared recorded data not present")
def test_detect_matches_the_reference_on_recorded_frames():
    model = default_affinity()
    for xy, theta in recorded_frames(step=4):
        assert_same_as_reference(xy, theta, model)


def test_detect_matches_the_reference_on_simulated_scenes():
    model = default_affinity()
    for xy, theta, _ in simulated_scenes(60):
        assert_same_as_reference(xy, theta, model)


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared recorded data not present")
def test_detect_matches_the_reference_everywhere():
    # The default model on every recorded frame and 200 scenes; each cross-validation model
    # on every third recorded frame (about 25 s).
    frames = recorded_frames() + [(xy, th) for xy, th, _ in simulated_scenes(200)]
    for xy, theta in frames:
        assert_same_as_reference(xy, theta, default_affinity())
    for folds in AFFINITY["cv"].values():
        for entry in folds.values():
            model = AffinityModel.from_dict(entry)
            for xy, theta in recorded_frames(step=3):
                assert_same_as_reference(xy, theta, model)


def test_clustering_is_exact_on_small_components():
    rng = np.random.default_rng(11)
    for n in (3, 5, 7, 9):
        for _ in range(20):
            w = rng.normal(size=(n, n))
            w = np.triu(w, 1)
            w = w + w.T
            i, j = np.triu_indices(n, 1)
            labels = correlation_clustering(n, i, j, w[i, j])
            value = sum(w[a, b] for a, b in zip(i, j) if labels[a] == labels[b])
            best = sum(w[a, b] for c in reference_clusters(w) for a in c for b in c if a < b)
            assert value == pytest.approx(best)


def test_default_detector_finds_simulated_groups():
    """200 seeded generated scenes (1-3 groups of every formation, outliers near groups,
    walkers), facings with 8 deg noise: the protocol at T = 1 and whole scenes right."""
    scenes = simulated_scenes(200, noise_deg=8.0)
    truths, found, exact = [], [], 0
    for xy, yaw, groups in scenes:
        det = detect(xy[:, 0], xy[:, 1], yaw).member_lists()
        truths.append(groups)
        found.append(det)
        exact += sorted(groups) == sorted(det)
    result = evaluate_frames(truths, found)
    # Measured 0.990 / 0.995 (T = 1 / 2/3) and 97 % whole scenes (docs/groups.md).
    assert result["T1"].f1 >= 0.96
    assert result["T2/3"].f1 >= 0.97
    assert exact / len(scenes) >= 0.92
    noisier = simulated_scenes(100, noise_deg=12.0, seed=1000)
    result = evaluate_frames(
        [g for *_, g in noisier],
        [detect(xy[:, 0], xy[:, 1], yaw).member_lists() for xy, yaw, _ in noisier],
    )
    assert result["T1"].f1 >= 0.93


def test_detect_is_fast():
    """The Perceiver calls detect() every frame: p50 CPU time on up to ten people, one thread.
    Measured about 0.2 ms on a loaded 2-core machine (docs/groups.md); the bound here only
    catches gross regressions."""
    import time

    scenes = [(xy, yaw) for xy, yaw, _ in simulated_scenes(40) if len(xy) <= 10]
    for xy, yaw in scenes[:3]:
        detect(xy[:, 0], xy[:, 1], yaw)
    times = []
    for xy, yaw in scenes * 3:
        start = time.thread_time()
        detect(xy[:, 0], xy[:, 1], yaw)
        times.append(time.thread_time() - start)
    assert float(np.median(times)) < 1e-3


def with_quantised_weights(model: AffinityModel, seed: int = 3) -> AffinityModel:
    """``model`` with random weights of its own for quantised frames."""
    rng = np.random.default_rng(seed)
    return AffinityModel(
        **{
            **model.as_dict(),
            "quantised_coef": tuple(rng.normal(0.0, 0.5, len(model.coef))),
            "quantised_intercept": -0.7,
            "member_quantised_coef": tuple(rng.normal(0.0, 0.5, len(model.member_coef))),
            "member_quantised_intercept": 0.4,
        }
    )


def test_quantised_weights_apply_to_quantised_frames_only():
    plain = default_affinity()
    model = with_quantised_weights(plain)
    xy, theta = two_groups_side_by_side()
    continuous = theta + 0.05
    quantised = np.round(theta / (math.pi / 2)) * (math.pi / 2)
    assert orientation_quantum(continuous) == 0.0 and orientation_quantum(quantised) > 0.0
    _, _, f = pair_features(xy, continuous, 0.0)
    np.testing.assert_array_equal(model.logits(f), plain.logits(f))
    _, _, f = pair_features(xy, quantised, orientation_quantum(quantised))
    assert not np.allclose(model.logits(f, True), plain.logits(f, True))
    np.testing.assert_array_equal(model.logits(f, False), plain.logits(f, False))
    # detect() picks the quantised weights exactly as the plain reference does.
    for angles in (continuous, quantised):
        assert_same_as_reference(xy, angles, model)
    frames = recorded_frames(step=10) if DATA.is_dir() else []
    for xy, theta in frames:
        assert_same_as_reference(xy, theta, model)
    with pytest.raises(ValueError, match="quantised_coef needs"):
        AffinityModel(**{**plain.as_dict(), "quantised_coef": (1.0, 2.0)})


def test_weighted_logistic_fits_a_quantised_block_only_when_asked_and_needed():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3))
    flags = np.arange(400) % 2 == 0
    # The label depends on feature 0 on continuous samples, on feature 1 on quantised ones.
    y = np.where(flags, x[:, 1] > 0, x[:, 0] > 0).astype(int)
    ones = np.ones(400)
    shared = _weighted_logistic([(x, y, 1.0, flags, ones)])
    assert shared.quantised_coef is None
    none_quantised = _weighted_logistic([(x, y, 1.0, np.zeros(400, bool), ones)], 1.0, True)
    assert none_quantised.quantised_coef is None
    own = _weighted_logistic([(x, y, 1.0, flags, ones)], 1.0, True)
    assert own.quantised_coef is not None and len(own.quantised_coef) == 3
    # Continuous: feature 0 decides; quantised: the added block moves the weight to feature 1.
    assert own.coef[0] > abs(own.coef[1])
    quantised_coef = own.coef + own.quantised_coef
    assert quantised_coef[1] > abs(quantised_coef[0])
    # Relative weights: a part's samples share its total weight in proportion.
    a = _weighted_logistic([(x, y, 1.0, flags, ones)])
    b = _weighted_logistic([(x, y, 1.0, flags, 5.0 * ones)])
    np.testing.assert_allclose(a.coef, b.coef)


def test_inner_halves_cut_every_split_in_two():
    rec_a, rec_b = object(), object()
    splits = [Split(rec_a, 0, 22), Split(rec_b, 37, 74)]  # type: ignore[arg-type]
    first, second = inner_halves(splits, "first"), inner_halves(splits, "second")
    assert [(s.start, s.stop) for s in first] == [(0, 11), (37, 55)]
    assert [(s.start, s.stop) for s in second] == [(11, 22), (55, 74)]
    assert [s.recording for s in second] == [rec_a, rec_b]
    with pytest.raises(ValueError, match="part must be one of"):
        inner_halves(splits, "third")


@pytest.mark.skipif(not (DATA / "Synth").is_dir(), reason="shared recorded data not present")
def test_select_options_judges_on_the_fitting_frames_and_keeps_the_first_of_equals():
    rec = load_recording(DATA / "Synth" / "Synth.json")
    tuning = {"Synth": [Split(rec, 0, 30)]}
    default = FitOptions()
    assert OPTION_GRID[0] == default and len(set(OPTION_GRID)) == len(OPTION_GRID)
    chosen, value = select_options(tuning, None, (default, FitOptions(logistic_c=0.1)))
    assert chosen in (default, FitOptions(logistic_c=0.1)) and 0.0 <= value <= 1.0
    # Equal settings score the same: the first stays.
    chosen, _ = select_options(tuning, None, (default, FitOptions()))
    assert chosen is default


def test_inner_select_needs_a_cv_plan(tmp_path, capsys):
    path = write_sequence(tmp_path / "tiny.json", [good_frame(0), good_frame(1)])
    code = main([str(path), "--tune", "all", "--inner-select", "default"])
    assert code == 2
    assert "--inner-select" in capsys.readouterr().err


def test_stored_inner_selection_says_what_it_chose():
    # CoffeeBreak's cv fits chose their settings by inner validation (docs/groups.md).
    chosen = [e for folds in AFFINITY["cv"].values() for e in folds.values() if "fit_options" in e]
    assert len(chosen) >= 2
    for entry in chosen:
        assert FitOptions.from_dict(entry["fit_options"]) in OPTION_GRID
        assert 0.0 <= entry["inner_validation"] <= 1.0
        assert AffinityModel.from_dict(entry).tuned_on == tuple(entry["tuned_on"])


def test_tracker_hysteresis_keeps_a_group_it_would_not_form():
    # An L-shaped pair; then the second person turns away (quantised facings, as in
    # CoffeeBreak). Without hysteresis the pair splits when it turns; with keep_bonus the
    # group found before survives, while the same pose never forms a group from scratch.
    model = replace(default_affinity(), memory=0.0)
    xy = np.array([[0.0, 0.0], [0.7, 0.8]])
    facing_l, turned = np.radians([90.0, 180.0]), np.radians([90.0, 90.0])
    assert detect(xy[:, 0], xy[:, 1], facing_l, affinity=model).member_lists() == [[0, 1]]
    assert detect(xy[:, 0], xy[:, 1], turned, affinity=model).member_lists() == []

    def run(keep: float, poses: list[np.ndarray]) -> list[list[list[int]]]:
        tracker = GroupTracker(affinity=replace(model, keep_bonus=keep))
        return [tracker.update(xy[:, 0], xy[:, 1], th, ids=[1, 2]).member_lists() for th in poses]

    poses = [turned, facing_l, facing_l, turned, turned]
    assert run(0.0, poses) == [[], [[0, 1]], [[0, 1]], [], []]
    assert run(2.0, poses) == [[], [[0, 1]], [[0, 1]], [[0, 1]], [[0, 1]]]
    with pytest.raises(ValueError, match="keep_bonus"):
        replace(model, keep_bonus=-1.0)


@pytest.mark.skipif(not (DATA / "CoffeeBreak").is_dir(), reason="shared recorded data not present")
@pytest.mark.parametrize("keep", [0.0, 1.5])
def test_fitting_sees_the_groups_the_tracker_finds(keep):
    # The grid search scores stream_groups; it must find exactly what the tracker reports.
    rec = load_recording(DATA / "CoffeeBreak" / "Seq1.json")
    split = Split(rec, 0, 30)
    model = replace(
        AffinityModel.from_dict(AFFINITY["cv"]["CoffeeBreak"]["first"]), keep_bonus=keep
    )
    stream = frame_samples(split, facing_memory=model.facing_memory)
    found = stream_groups(
        stream, model, model.memory, model.bias, model.member_threshold, keep=keep
    )
    _, tracked, _ = run_splits([split], tracker_factory("affinity", GroupParams(), model))
    assert [sorted(map(sorted, g)) for g in found] == [sorted(map(sorted, g)) for g in tracked]
