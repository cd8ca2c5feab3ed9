"""The Perceiver's outputs pinned bitwise on seeded rendered frames.

``tests/data/perceiver_pinned.json`` holds what the Perceiver gave on these frames before its
per-frame work was made cheaper (recorded by running this module as a script with the earlier
code first on the path: ``PYTHONPATH=OLD_TREE python tests/test_perceiver_pinned.py``). Speed
work must leave every formation, angle bin, member, outlier, centre, spot and person estimate
as it was; a change that means to change them re-records the file and says why.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _pinned import assert_pinned, library_versions, skip_unless_recorded_libraries

PINNED = Path(__file__).resolve().parent / "data" / "perceiver_pinned.json"


def _frames() -> list[tuple[Any, Any, np.ndarray | None]]:
    """(camera, detections, depth or None) of a few seeded frames: the benchmark's scenes
    (a triangle and two outliers) and the default config's (every formation), with depth and
    without."""
    from fjoin_env.camera import EgoCamera
    from fjoin_env.config import default_config, merge_config, validate_config
    from fjoin_env.scene import build_scene
    from perception.detector import KeypointDetector

    bench = {
        "scene": {
            "formations": ["triangle"],
            "outliers": [2, 2],
            "outlier_kinds": ["alone", "near_group"],
            "clutter": [1, 1],
        }
    }
    out = []
    for seed, overrides, n in ((0, bench, 8), (7, {}, 16)):
        cfg = validate_config(merge_config(default_config(), overrides))
        rng = np.random.default_rng(seed)
        camera = EgoCamera(cfg["camera"])
        detector = KeypointDetector()
        for i in range(n):
            scene = build_scene(cfg, rng)
            frame = camera.render(scene, tuple(scene.robot_start), 0.1 * i - 0.4, rng)
            detections = detector.detect(frame, rng)
            out.append((camera, detections, frame.depth if i % 3 else None))
    return out


def _hex(values: Any) -> list[str]:
    return [float(v).hex() for v in np.asarray(values, dtype=float).ravel()]


def _inputs_digest(frames: list[tuple[Any, Any, np.ndarray | None]]) -> str:
    digest = hashlib.sha256()
    for _, detections, depth in frames:
        for pose in detections.poses:
            digest.update(np.ascontiguousarray(pose.keypoints, dtype=np.float64).tobytes())
        digest.update(b"depth" if depth is not None else b"none")
    return digest.hexdigest()


def _summary(estimate: Any) -> dict[str, Any]:
    return {
        "people": [
            {"position": _hex(p.position), "yaw": _hex([p.yaw]), "confidence": _hex([p.confidence]),
             "source": p.source}
            for p in estimate.people
        ],
        "groups": [
            {"members": [int(m) for m in g.members], "center": _hex(g.center),
             "radius": _hex([g.radius]), "spots": _hex(g.spots), "formation": g.formation,
             "formation_confidence": _hex([g.formation_confidence]),
             "view_angle": _hex([g.view_angle]), "view_bin": int(g.view_bin),
             "confidence": _hex([g.confidence]), "methods": dict(sorted(g.methods.items()))}
            for g in estimate.groups
        ],
        "outliers": [int(i) for i in estimate.outliers],
        "target": estimate.target,
    }  # fmt: skip


def _run() -> dict[str, Any]:
    from perception.ground import CameraMount
    from perception.perceiver import Perceiver

    frames = _frames()
    camera = frames[0][0]
    mount = CameraMount.from_camera_config(camera.config)
    world = Perceiver(camera.intrinsics, mount)
    crf = Perceiver(camera.intrinsics, mount, grouping="crf")
    return {
        "versions": library_versions(),
        "inputs": _inputs_digest(frames),
        "world": [_summary(world.from_detections(d, depth)) for _, d, depth in frames],
        "crf": [_summary(crf.from_detections(d, depth)) for _, d, depth in frames],
        "point_target": [
            _summary(world.from_detections(d, depth, target=(3.0, 1.0)))
            for _, d, depth in frames[:6]
        ],
    }


@pytest.fixture(scope="module")
def runs() -> tuple[dict[str, Any], dict[str, Any]]:
    return json.loads(PINNED.read_text()), _run()


def test_the_pinned_frames_are_the_recorded_ones(runs):
    pinned, now = runs
    skip_unless_recorded_libraries(pinned)
    assert now["inputs"] == pinned["inputs"], (
        "the rendered frames or their detections changed (fjoin_env or the detector, not the "
        "Perceiver): re-record tests/data/perceiver_pinned.json from the code before the change"
    )
    # The frames exercise the learned classifiers, outliers and depth-less frames.
    groups = [g for frame in pinned["world"] for g in frame["groups"]]
    assert sum(g["methods"]["formation"] == "svm" for g in groups) >= 10
    assert any(frame["outliers"] for frame in pinned["world"])


@pytest.mark.parametrize("mode", ["world", "crf", "point_target"])
def test_the_perceiver_gives_the_pinned_outputs_bitwise(runs, mode):
    pinned, now = runs
    assert_pinned(pinned, now, mode, "frame")


if __name__ == "__main__":
    PINNED.write_text(json.dumps(_run(), indent=None, separators=(",", ":")) + "\n")
    print(f"recorded {PINNED} with perception from {sys.modules['perception'].__file__}")
