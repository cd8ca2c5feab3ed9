"""The world-frame group detector's outputs pinned bitwise on seeded scenes.

``tests/data/groups_pinned.json`` holds what :func:`perception.groups.detect` and
:class:`perception.groups.GroupTracker` gave on these scenes before their per-call work was
made cheaper (recorded by running this module as a script with the earlier code first on the
path: ``PYTHONPATH=OLD_TREE python tests/test_groups_pinned.py``). Speed work must leave every
member, singleton, label, centre, radius, cost, energy and quantum as it was, to the last bit;
a change that means to change them re-records the file and says why.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _pinned import assert_pinned, library_versions, skip_unless_recorded_libraries

PINNED = Path(__file__).resolve().parent / "data" / "groups_pinned.json"


def _scenes() -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(xy, theta, metres_per_unit) of seeded scenes: generated ones (one to three groups,
    outliers, 8 deg facing noise), random small crowds of 2-6 people (what the Perceiver
    sees), some with quantised facings or snapped positions, some in centimetres, and
    crowds of 6-10 around three centres."""
    from fjoin_env.config import default_config, merge_config
    from fjoin_env.scene import build_scene

    config = merge_config(
        default_config(),
        {"scene": {"n_groups": [1, 3], "clutter": [0, 0]}, "room": {"size": [12.0, 12.0]}},
    )
    scenes = []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        scene = build_scene(config, rng)
        yaw = scene.body_yaw + rng.normal(0.0, math.radians(8.0), scene.n_people)
        scenes.append((np.array(scene.positions, dtype=float), yaw, 1.0))
    rng = np.random.default_rng(2024)
    for k in range(90):
        n = int(rng.integers(0, 7))
        xy = rng.uniform(-2.0, 2.0, (n, 2)) * rng.choice([0.5, 1.0, 1.5])
        theta = rng.uniform(-math.pi, math.pi, n)
        if k % 3 == 0:  # facings on the 45 deg lattice: the quantised weights and dead zone
            theta = np.round(theta / (math.pi / 4)) * (math.pi / 4)
        if k % 5 == 0:  # snapped positions: exact ties in distances and projections
            xy = np.round(xy, 1)
        scenes.append((xy, theta, 0.01 if k % 7 == 0 else 1.0))
    for _ in range(60):  # crowds of 6-10 in rings: components split into several groups
        n = int(rng.integers(6, 11))
        centres = rng.uniform(-2.5, 2.5, (3, 2))[rng.integers(0, 3, n)]
        around = rng.uniform(-math.pi, math.pi, n)
        xy = centres + 0.7 * np.stack([np.cos(around), np.sin(around)], axis=1)
        theta = around + math.pi + rng.normal(0.0, 0.5, n)
        scenes.append((xy, theta, 1.0))
    return scenes


def _tracks() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(xy, theta, ids) per frame of a seeded sequence: two groups drifting and turning, a
    walker passing, one person leaving and coming back."""
    rng = np.random.default_rng(99)
    base = np.array([[0.0, 0.0], [1.2, 0.1], [0.6, 1.0], [3.5, 0.0], [4.5, 0.2], [2.0, -2.0]])
    facing = np.array([0.7, 2.5, -1.6, 0.1, 3.0, 1.5])
    frames = []
    for t in range(16):
        xy = base + rng.normal(0.0, 0.05, base.shape)
        xy[5] += (0.25 * t, 0.2 * t)  # the walker
        theta = facing + rng.normal(0.0, 0.15, len(facing))
        ids = np.arange(len(base))
        keep = np.ones(len(base), dtype=bool)
        if 6 <= t < 9:
            keep[2] = False
        frames.append((xy[keep], theta[keep], ids[keep]))
    return frames


def _hex(values: Any) -> list[str]:
    return [float(v).hex() for v in np.asarray(values, dtype=float).ravel()]


def _summary(detection: Any) -> dict[str, Any]:
    return {
        "groups": [
            {"members": [int(m) for m in g.members], "center": _hex(g.center),
             "radius": _hex([g.radius]), "cost": _hex([g.cost])}
            for g in detection.groups
        ],
        "singletons": [int(i) for i in detection.singletons],
        "labels": [int(i) for i in detection.labels],
        "energy": _hex([detection.energy]),
        "quantum": _hex([detection.quantum]),
    }  # fmt: skip


def _inputs_digest(scenes: list[tuple[np.ndarray, np.ndarray, float]]) -> str:
    digest = hashlib.sha256()
    for xy, theta, unit in scenes:
        digest.update(np.ascontiguousarray(xy, dtype=float).tobytes())
        digest.update(np.ascontiguousarray(theta, dtype=float).tobytes())
        digest.update(float(unit).hex().encode())
    return digest.hexdigest()


def _run() -> dict[str, Any]:
    from perception.groups import AFFINITY, AffinityModel, GroupTracker, detect

    scenes = _scenes()
    detected = []
    for xy, theta, unit in scenes:
        x, y = xy[:, 0] / unit, xy[:, 1] / unit
        detected.append(_summary(detect(x, y, theta, metres_per_unit=unit)))
    # The cross-validation models too (other weights, clusterings and group orders), kept
    # short: one digest of each model's summaries.
    cv = []
    for dataset, folds in sorted(AFFINITY["cv"].items()):
        for fold, entry in sorted(folds.items()):
            model = AffinityModel.from_dict(entry)
            summaries = [
                _summary(detect(xy[:, 0], xy[:, 1], theta, affinity=model))
                for xy, theta, _ in scenes
            ]
            text = json.dumps(summaries, separators=(",", ":")).encode()
            cv.append(f"{dataset}/{fold} {hashlib.sha256(text).hexdigest()}")
    tracker = GroupTracker()
    tracked = [_summary(tracker.update(xy[:, 0], xy[:, 1], th, ids)) for xy, th, ids in _tracks()]
    return {
        "versions": library_versions(),
        "inputs": _inputs_digest(scenes),
        "detect": detected,
        "cv": cv,
        "tracker": tracked,
    }


@pytest.fixture(scope="module")
def runs() -> tuple[dict[str, Any], dict[str, Any]]:
    return json.loads(PINNED.read_text()), _run()


def test_the_pinned_scenes_are_the_recorded_ones(runs):
    pinned, now = runs
    skip_unless_recorded_libraries(pinned)
    assert now["inputs"] == pinned["inputs"], (
        "the generated scenes changed (fjoin_env, not the detector): re-record "
        "tests/data/groups_pinned.json from the code before the change"
    )
    # The scenes exercise groups, several groups, singletons, quantised frames and merges.
    frames = pinned["detect"]
    assert sum(len(f["groups"]) >= 2 for f in frames) >= 10
    assert sum(bool(f["singletons"]) and bool(f["groups"]) for f in frames) >= 20
    assert sum(float.fromhex(f["quantum"][0]) > 0 for f in frames) >= 20
    assert sum(bool(f["groups"]) for f in pinned["tracker"]) >= 12


@pytest.mark.parametrize("mode", ["detect", "cv", "tracker"])
def test_detection_gives_the_pinned_outputs_bitwise(runs, mode):
    pinned, now = runs
    assert_pinned(pinned, now, mode, "scene")


if __name__ == "__main__":
    PINNED.write_text(json.dumps(_run(), indent=None, separators=(",", ":")) + "\n")
    print(f"recorded {PINNED} with perception from {sys.modules['perception'].__file__}")
