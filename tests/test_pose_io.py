"""Readers and writers of real pose estimators' output: real-shaped files in, clear errors out."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from perception.keypoints import KEYPOINT_INDEX, Detections, Pose
from perception.pose_io import (
    VISIBILITY_SCORES,
    PoseFileError,
    parse_coco,
    parse_tfjs,
    read_coco,
    read_tfjs,
    write_coco,
    write_tfjs,
)

DATA = Path(__file__).parent / "data"
SIZE = (640, 480)


def load(name: str) -> Any:
    return json.loads((DATA / name).read_text())


def dump(tmp_path: Path, name: str, data: Any) -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


# ------------------------------------------------------------------ real-shaped files accepted


def test_posenet_file_is_read_with_parts_in_coco_order() -> None:
    raw = load("posenet_multi.json")
    detections = read_tfjs(DATA / "posenet_multi.json", image_size=SIZE)
    assert len(detections) == 3 and detections.image_size == SIZE
    # Detections orders people left to right; the file's first person is the leftmost.
    first = detections.poses[0]
    nose = raw[0]["keypoints"][0]
    expected = [nose["position"]["x"], nose["position"]["y"], nose["score"]]
    assert first.keypoints[KEYPOINT_INDEX["nose"]].tolist() == expected
    assert first.score == raw[0]["score"] and first.track_id == -1
    centres = [p.center_x() for p in detections.poses]
    assert centres == sorted(centres)


def test_posenet_keypoint_order_does_not_matter() -> None:
    raw = load("posenet_multi.json")
    shuffled = copy.deepcopy(raw)
    for pose in shuffled:
        pose["keypoints"].reverse()
    a = parse_tfjs(raw, image_size=SIZE)
    b = parse_tfjs(shuffled, image_size=SIZE)
    np.testing.assert_array_equal(a.array(), b.array())


def test_movenet_file_keeps_tracker_ids_and_ignores_boxes() -> None:
    raw = load("movenet_multi.json")
    detections = read_tfjs(DATA / "movenet_multi.json", image_size=SIZE)
    assert sorted(p.track_id for p in detections.poses) == [1, 2]
    by_id = {p.track_id: p for p in detections.poses}
    wrist = raw[1]["keypoints"][KEYPOINT_INDEX["right_wrist"]]
    expected = [wrist["x"], wrist["y"], wrist["score"]]
    assert by_id[2].keypoints[KEYPOINT_INDEX["rightWrist"]].tolist() == expected


def test_wrapper_carries_the_image_size() -> None:
    raw = {"poses": load("posenet_multi.json"), "image_size": [1280, 720]}
    assert parse_tfjs(raw).image_size == (1280, 720)
    raw2 = {"poses": load("posenet_multi.json"), "width": 800, "height": 600}
    assert parse_tfjs(raw2).image_size == (800, 600)
    # Keypoints far outside the image say the size is not the image's (a 640 x 480 file).
    too_small = {"poses": load("posenet_multi.json"), "width": 320, "height": 240}
    with pytest.raises(
        PoseFileError, match=r"pose 0: keypoints \(.*\): .* lies outside the 320 x 240"
    ):
        parse_tfjs(too_small)
    with pytest.raises(PoseFileError, match="image_id 139, pose 0: .* outside the 320 x 240"):
        read_coco(DATA / "coco_results.json", image_size=(320, 240))
    far = load("posenet_multi.json")
    far[1]["keypoints"][0]["position"]["x"] = 1e300
    with pytest.raises(PoseFileError, match="pose 1: keypoints \\(nose\\): \\(1e\\+300"):
        parse_tfjs(far, image_size=SIZE)
    # A file's own image size wins over none given, and disagrees with a different one.
    truth = load("coco_ground_truth.json")
    with pytest.raises(PoseFileError, match="file says .* but image_size=\\(800, 600\\)"):
        parse_coco(truth, image_size=(800, 600))
    assert len(parse_tfjs({"poses": []}, image_size=SIZE)) == 0


def test_coco_results_are_grouped_by_image() -> None:
    raw = load("coco_results.json")
    by_image = read_coco(DATA / "coco_results.json", image_size=SIZE)
    assert list(by_image) == [139, 785]
    assert [len(d) for d in by_image.values()] == [3, 2]
    assert all(d.image_size == SIZE for d in by_image.values())
    scores = sorted(p.score for p in by_image[139].poses)
    assert scores == sorted(r["score"] for r in raw if r["image_id"] == 139)
    first = raw[0]["keypoints"]
    leftmost = by_image[139].poses[0]
    np.testing.assert_array_equal(leftmost.keypoints.reshape(-1), first)


def test_coco_per_image_sizes() -> None:
    by_image = read_coco(DATA / "coco_results.json", image_sizes={139: (640, 427), 785: (640, 425)})
    assert by_image[139].image_size == (640, 427) and by_image[785].image_size == (640, 425)


def test_coco_ground_truth_visibility_flags_become_scores() -> None:
    raw = load("coco_ground_truth.json")
    by_image = read_coco(DATA / "coco_ground_truth.json")
    detections = by_image[139]
    assert detections.image_size == (640, 480)  # from the file's "images"
    flags = np.array(raw["annotations"][1]["keypoints"]).reshape(17, 3)[:, 2]
    second = detections.poses[1]
    expected = [VISIBILITY_SCORES[int(v)] for v in flags]
    np.testing.assert_array_equal(second.scores, expected)
    # No score in ground truth: the pose score is the mean keypoint score.
    assert second.score == pytest.approx(np.mean(expected))


def test_coco_third_value_auto_and_forced(tmp_path: Path) -> None:
    ones = [{"image_id": 1, "category_id": 1, "keypoints": [10.0, 20.0, 1.0] * 17, "score": 0.9}]
    path = dump(tmp_path, "ones.json", ones)
    # All ones and no two: auto reads scores (a flag file would mark its visible joints 2).
    assert read_coco(path, image_size=SIZE)[1].poses[0].scores.tolist() == [1.0] * 17
    as_flags = read_coco(path, image_size=SIZE, third="visibility")[1].poses[0]
    assert as_flags.scores.tolist() == [VISIBILITY_SCORES[1]] * 17
    twos = [{**ones[0], "keypoints": [10.0, 20.0, 2.0] * 17}]
    path2 = dump(tmp_path, "twos.json", twos)
    assert read_coco(path2, image_size=SIZE)[1].poses[0].scores.tolist() == [1.0] * 17
    with pytest.raises(PoseFileError, match="outside"):
        read_coco(path2, image_size=SIZE, third="score")


# ------------------------------------------------------------------ round trips


def _random_detections(rng: np.random.Generator, n: int, track: bool) -> Detections:
    poses = []
    for i in range(n):
        kp = np.column_stack(
            [rng.uniform(0, 640, 17), rng.uniform(0, 480, 17), rng.uniform(0, 1, 17)]
        )
        poses.append(Pose(kp, float(kp[:, 2].mean()), track_id=i if track else -1))
    return Detections(poses, image_size=SIZE)


@pytest.mark.parametrize("flavour", ["posenet", "movenet"])
@pytest.mark.parametrize("wrap", [True, False])
def test_tfjs_round_trip(tmp_path: Path, flavour: str, wrap: bool) -> None:
    detections = _random_detections(np.random.default_rng(3), 4, track=flavour == "movenet")
    path = tmp_path / "frame.json"
    write_tfjs(path, detections, flavour=flavour, wrap=wrap)  # type: ignore[arg-type]
    back = read_tfjs(path, image_size=None if wrap else SIZE)
    assert back.image_size == SIZE
    np.testing.assert_array_equal(back.array(), detections.array())  # exact: repr floats
    assert [p.score for p in back.poses] == [p.score for p in detections.poses]
    assert [p.track_id for p in back.poses] == [p.track_id for p in detections.poses]


@pytest.mark.parametrize("with_images", [True, False])
def test_coco_round_trip(tmp_path: Path, with_images: bool) -> None:
    rng = np.random.default_rng(4)
    frames = {7: _random_detections(rng, 3, True), 12: _random_detections(rng, 1, False)}
    path = tmp_path / "results.json"
    write_coco(path, frames, with_images=with_images)
    back = read_coco(path, image_size=None if with_images else SIZE)
    assert list(back) == [7, 12]
    for image_id, detections in frames.items():
        np.testing.assert_array_equal(back[image_id].array(), detections.array())
        assert [p.track_id for p in back[image_id].poses] == [p.track_id for p in detections.poses]


def test_writers_refuse_non_finite_keypoints(tmp_path: Path) -> None:
    kp = np.zeros((17, 3))
    kp[3, 0] = np.nan
    detections = Detections([Pose(kp, 0.5)], image_size=SIZE)
    with pytest.raises(ValueError, match="pose 0"):
        write_tfjs(tmp_path / "x.json", detections)
    with pytest.raises(ValueError, match="image_id 1: pose 0"):
        write_coco(tmp_path / "y.json", {1: detections})


# ------------------------------------------------------------------ malformed input rejected


def _set(path: list, value: Any) -> Any:
    def change(data: Any) -> Any:
        data = copy.deepcopy(data)
        target = data
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = value
        return data

    return change


_DELETE = object()

# (case, change to the PoseNet fixture, words the message must hold besides the file name)
TFJS_BAD = [
    ("wrong count", lambda d: [d[0], {**d[1], "keypoints": d[1]["keypoints"][:16]}],
     ["pose 1", "keypoints", "got 16"]),
    ("NaN", _set([1, "keypoints", 4, "position", "x"], float("nan")),
     ["pose 1", "keypoints[4].position.x", "not a finite"]),
    ("score above 1", _set([1, "keypoints", 5, "score"], 1.3),
     ["pose 1", "keypoints[5].score", "outside [0, 1]"]),
    ("negative pose score", _set([2, "score"], -0.1), ["pose 2", "score", "outside"]),
    ("unknown part", _set([1, "keypoints", 2, "part"], "leftEyebrow"),
     ["pose 1", "keypoints[2].part", "unknown part 'leftEyebrow'"]),
    ("repeated part", _set([1, "keypoints", 2, "part"], "nose"),
     ["pose 1", "keypoints[2].part", "twice"]),
    ("missing keypoint score", _set([1, "keypoints", 6, "score"], _DELETE),
     ["pose 1", "keypoints[6].score", "missing"]),
    ("missing y", _set([1, "keypoints", 6, "position", "y"], _DELETE),
     ["pose 1", "keypoints[6].position.y", "missing"]),
    ("missing pose score", _set([0, "score"], _DELETE), ["pose 0", "score", "missing"]),
    ("missing keypoints", _set([0, "keypoints"], _DELETE), ["pose 0", "keypoints", "missing"]),
    ("string coordinate", _set([1, "keypoints", 0, "position", "x"], "301.4"),
     ["pose 1", "keypoints[0].position.x", "expected a number, got str"]),
    ("bool score", _set([1, "keypoints", 0, "score"], True),
     ["pose 1", "keypoints[0].score", "got bool"]),
    ("pose not an object", _set([1], [1, 2, 3]), ["pose 1", "expected an object"]),
    ("keypoints not a list", _set([1, "keypoints"], {"nose": 1}), ["pose 1", "keypoints"]),
    ("not a list", lambda d: {"people": d}, ["poses", "missing"]),
]  # fmt: skip


@pytest.mark.parametrize(("case", "change", "words"), TFJS_BAD, ids=[c[0] for c in TFJS_BAD])
def test_malformed_tfjs_names_file_pose_and_field(
    tmp_path: Path, case: str, change: Any, words: list[str]
) -> None:
    path = dump(tmp_path, "bad_posenet.json", change(load("posenet_multi.json")))
    with pytest.raises(PoseFileError) as info:
        read_tfjs(path, image_size=SIZE)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, (case, message)


def test_movenet_missing_x_is_named(tmp_path: Path) -> None:
    path = dump(
        tmp_path,
        "bad_movenet.json",
        _set([0, "keypoints", 3, "x"], _DELETE)(load("movenet_multi.json")),
    )
    with pytest.raises(
        PoseFileError, match=r"bad_movenet.json: pose 0: keypoints\[3\]\.x: missing"
    ):
        read_tfjs(path, image_size=SIZE)


def test_tfjs_without_image_size_says_how_to_give_it() -> None:
    with pytest.raises(PoseFileError, match="image_size"):
        read_tfjs(DATA / "posenet_multi.json")
    with pytest.raises(PoseFileError, match="file says"):
        parse_tfjs({"poses": [], "image_size": [640, 480]}, image_size=(320, 240))


def test_unreadable_and_invalid_json_files(tmp_path: Path) -> None:
    with pytest.raises(PoseFileError, match="cannot read"):
        read_tfjs(tmp_path / "absent.json", image_size=SIZE)
    broken = tmp_path / "broken.json"
    broken.write_text('[{"score": 0.5,')
    with pytest.raises(PoseFileError, match="broken.json: not valid JSON"):
        read_tfjs(broken, image_size=SIZE)


COCO_BAD = [
    ("wrong count", _set([3, "keypoints"], [1.0] * 50), ["result 3 (image_id 785)", "keypoints",
                                                         "expected 51", "got 50"]),
    ("NaN", _set([1, "keypoints", 9], float("nan")), ["result 1 (image_id 139)", "keypoints[9]",
                                                      "not a finite"]),
    ("score above 1", _set([4, "keypoints", 14], 3.5),
     ["result 4 (image_id 785)", "keypoints[14] (right_ear score)", "outside [0, 1]"]),
    ("pose score", _set([0, "score"], 7.0), ["result 0 (image_id 139)", "score", "outside"]),
    ("missing score", _set([2, "score"], _DELETE), ["result 2", "score", "missing"]),
    ("missing image_id", _set([2, "image_id"], _DELETE), ["result 2", "image_id", "missing"]),
    ("wrong category", _set([2, "category_id"], 3), ["result 2", "category_id", "got 3"]),
    ("bad image_id type", _set([2, "image_id"], [139]), ["result 2", "image_id"]),
    ("keypoints not a list", _set([2, "keypoints"], "1 2 3"), ["result 2", "keypoints",
                                                               "expected a list"]),
]  # fmt: skip


@pytest.mark.parametrize(("case", "change", "words"), COCO_BAD, ids=[c[0] for c in COCO_BAD])
def test_malformed_coco_names_file_result_and_field(
    tmp_path: Path, case: str, change: Any, words: list[str]
) -> None:
    path = dump(tmp_path, "bad_coco.json", change(load("coco_results.json")))
    with pytest.raises(PoseFileError) as info:
        read_coco(path, image_size=SIZE)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, (case, message)


def test_coco_bad_visibility_flag(tmp_path: Path) -> None:
    data = _set(["annotations", 0, "keypoints", 5], 3)(load("coco_ground_truth.json"))
    path = dump(tmp_path, "gt.json", data)
    with pytest.raises(PoseFileError, match=r"result 0 \(image_id 139\): keypoints\[5\]"):
        read_coco(path, third="visibility")


def test_coco_missing_image_size(tmp_path: Path) -> None:
    with pytest.raises(PoseFileError, match="image_id 139.*image_size"):
        read_coco(DATA / "coco_results.json")


def test_read_keypoints_tells_the_formats_apart(tmp_path):
    from perception.pose_io import read_keypoints

    kind, frames = read_keypoints(DATA / "movenet_multi.json", image_size=SIZE)
    assert kind == "tfjs" and list(frames) == ["movenet_multi.json"]
    direct = read_tfjs(DATA / "movenet_multi.json", SIZE).poses
    got = frames["movenet_multi.json"].poses
    assert len(got) == len(direct) == 2
    assert all(np.array_equal(a.keypoints, b.keypoints) for a, b in zip(got, direct))
    kind, frames = read_keypoints(DATA / "coco_results.json", image_size=SIZE)
    assert kind == "coco" and set(frames) == set(read_coco(DATA / "coco_results.json", SIZE))
    assert read_keypoints(DATA / "coco_ground_truth.json")[0] == "coco"
    with pytest.raises(ValueError, match="unknown keypoint format 'yaml'"):
        read_keypoints(DATA / "movenet_multi.json", format="yaml")
    with pytest.raises(PoseFileError, match="expected 17 keypoints"):
        read_keypoints(DATA / "coco_results.json", image_size=SIZE, format="tfjs")
