"""Where a group's o-space is, from its members' positions and facings (perception.ospace)."""

import math

import numpy as np
import pytest

from fjoin_env.config import default_config, merge_config
from fjoin_env.formations import FORMATIONS
from fjoin_env.scene import build_scene
from perception.ospace import absorb, ospace_center


def facing(xy: np.ndarray, center: np.ndarray) -> np.ndarray:
    rel = center - xy
    return np.arctan2(rel[:, 1], rel[:, 0])


def test_ring_centre_is_the_circle_through_the_members():
    center = np.array([2.0, -1.0])
    ang = np.radians([10.0, 80.0, 170.0, 250.0, 320.0])
    xy = center + 1.1 * np.stack([np.cos(ang), np.sin(ang)], 1)
    votes = center + [0.3, 0.2]  # the detector's centre, off by 0.36 m
    np.testing.assert_allclose(ospace_center(xy, facing(xy, center), votes), center, atol=1e-9)


def test_one_member_seen_from_behind_does_not_spoil_the_ring():
    center = np.zeros(2)
    ang = np.radians([90.0, 180.0, 270.0])
    xy = 0.9 * np.stack([np.cos(ang), np.sin(ang)], 1)
    yaw = facing(xy, center)
    yaw[1] += math.pi  # orientation estimate flipped
    np.testing.assert_allclose(ospace_center(xy, yaw, center + 0.4), center, atol=1e-9)
    yaw[0] += math.pi  # two of three wrong: not a conversation circle, keep the votes
    np.testing.assert_allclose(ospace_center(xy, yaw, center + 0.4), center + 0.4)


@pytest.mark.parametrize(
    ("xy", "yaw", "expected"),
    [
        # face to face: between them
        ([[0.0, 0.6], [0.0, -0.6]], [-math.pi / 2, math.pi / 2], [0.0, 0.0]),
        # L-shaped: the right angle's corner, on the side they face
        ([[-1.0, 0.0], [0.0, -1.0]], [0.0, math.pi / 2], [0.0, 0.0]),
        # side by side, facing +x: the shared space 0.6 m in front
        ([[0.0, 0.45], [0.0, -0.45]], [-0.2, 0.2], [0.6, 0.0]),
        # still side by side with facings 55 deg apart, as estimated ones can be
        ([[0.0, 0.45], [0.0, -0.45]], [-0.48, 0.48], [0.6, 0.0]),
    ],
)
def test_pair_centre_follows_the_pair_shape(xy, yaw, expected):
    got = ospace_center(np.array(xy), np.array(yaw), np.array(expected) + [0.2, -0.1])
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_on_generated_groups_the_centre_is_within_a_few_centimetres():
    config = default_config()
    rng = np.random.default_rng(0)
    for kind in FORMATIONS:
        errors = []
        for seed in range(40):
            kind_config = merge_config(config, {"scene": {"formations": [kind]}})
            scene = build_scene(kind_config, np.random.default_rng(seed))
            g = scene.target
            yaw = scene.body_yaw[g.members] + rng.normal(0.0, math.radians(6.0), len(g.members))
            got = ospace_center(scene.positions[g.members], yaw, g.center + [0.25, 0.0])
            errors.append(float(np.hypot(*(got - g.center))))
        # Side by side, the depth of the shared space is unobservable (0.45-0.65 m).
        assert np.median(errors) < (0.1 if kind == "side-by-side" else 0.06), kind


def test_the_side_by_side_window_is_a_parameter():
    # 55 deg apart: side by side by default (65), an L by recognise's 45 (PPO policy files up
    # to version 6 were trained behind it).
    xy, yaw, votes = np.array([[0.0, 0.45], [0.0, -0.45]]), np.array([-0.48, 0.48]), np.zeros(2)
    np.testing.assert_allclose(ospace_center(xy, yaw, votes), [0.6, 0.0], atol=1e-9)
    got = ospace_center(xy, yaw, votes, side_by_side_within_deg=45.0)
    np.testing.assert_allclose(got, [0.45, 0.0], atol=1e-9)


def test_pairs_with_estimated_facings_keep_their_shape():
    # Facings as perception estimates them (12 deg off): a side-by-side pair read as an L puts
    # its centre, and the joining spot with it, short of the shared space, inside the o-space.
    config = default_config()
    rng = np.random.default_rng(1)
    for kind in ("side-by-side", "L-shaped"):
        short = []
        for seed in range(200):
            kind_config = merge_config(config, {"scene": {"formations": [kind]}})
            scene = build_scene(kind_config, np.random.default_rng(seed))
            g = scene.target
            xy = scene.positions[g.members]
            yaw = scene.body_yaw[g.members] + rng.normal(0.0, math.radians(12.0), 2)
            got = ospace_center(xy, yaw, g.center + [0.25, 0.0])
            outward = (g.center - xy.mean(axis=0)) / np.hypot(*(g.center - xy.mean(axis=0)))
            short.append(float((g.center - got) @ outward))
        short = np.array(short)
        assert np.mean(short > 0.15) < 0.04, kind  # 8 % of side-by-side pairs at 45 deg
        assert np.mean(short < -0.15) < 0.1, kind


def test_degenerate_input_keeps_the_votes():
    votes = np.array([1.0, 2.0])
    np.testing.assert_allclose(ospace_center(np.zeros((1, 2)), np.zeros(1), votes), votes)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(ospace_center(line, np.zeros(3), votes), votes)
    nan = np.array([[0.0, np.nan], [1.0, 0.0]])
    np.testing.assert_allclose(ospace_center(nan, np.zeros(2), votes), votes)
    with pytest.raises(ValueError, match="2 positions but 3 orientations"):
        ospace_center(np.zeros((2, 2)), np.zeros(3), votes)


def test_absorb_regrows_a_split_circle_and_leaves_people_facing_away():
    center = np.zeros(2)
    ang = np.radians(np.arange(0.0, 360.0, 60.0))
    ring = 1.2 * np.stack([np.cos(ang), np.sin(ang)], 1)
    away = np.array([[0.0, 2.0]])  # beside the circle, facing away from it
    xy = np.vstack([ring, away])
    yaw = np.concatenate([facing(ring, center), [math.pi / 2]])
    grown = absorb(xy, yaw, [0, 1, 2], [[3, 4], [5], [6]])
    assert sorted(grown) == [0, 1, 2, 3, 4, 5]


def test_absorb_leaves_someone_facing_a_pair_from_across_the_room():
    # Found on seed 5026: any three people lie on a circle, so a pair and someone 3 m away
    # facing roughly their way made a 1.8 m "ring", and the robot joined it 2 m from the pair.
    xy = np.array([[1.78, 3.56], [2.44, 2.98], [5.27, 3.92]])
    yaw = np.radians([20.0, 101.0, 187.0])
    assert absorb(xy, yaw, [0, 1], [[2]]) == [0, 1]
    # Someone a metre from the pair, on their ring and facing its centre, joins it.
    ang = np.radians([120.0, 200.0, 280.0])
    ring = 0.8 * np.stack([np.cos(ang), np.sin(ang)], 1)
    assert absorb(ring, facing(ring, np.zeros(2)), [0, 1], [[2]]) == [0, 1, 2]


def test_absorb_leaves_an_outlier_beside_a_pair_who_faces_the_three_person_ring():
    # Seed 30035: an L-shaped pair and a near-group outlier 0.8 m off their ring, turned 60
    # deg from their o-space. The circle through all three is faced by each within 45 deg,
    # and the robot joined that triangle 1.5 m from the pair's spot.
    xy = np.array([[5.48, 5.57], [4.67, 4.68], [5.06, 2.99]])
    yaw = np.radians([-83.0, 18.0, 15.0])
    assert absorb(xy, yaw, [0, 1], [[2]]) == [0, 1]
    # The pair's centre depends on the side-by-side window: facings 101 deg apart are an L
    # under the default window, side by side under a window wider than that.
    assert absorb(xy, yaw, [0, 1], [[2]], side_by_side_within_deg=120.0) == [0, 1]
    # A third member on the pair's ring facing their centre still joins (a split triangle).
    center = np.array([5.5, 4.65])
    third = center + 0.87 * np.array([math.cos(-1.2), math.sin(-1.2)])
    ring = np.vstack([xy[:2], third])
    yaw_ring = np.concatenate([yaw[:2], facing(third[None, :], center)])
    assert absorb(ring, yaw_ring, [0, 1], [[2]]) == [0, 1, 2]
