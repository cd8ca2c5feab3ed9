"""Read and write real pose estimators' output as :class:`~perception.keypoints.Detections`.

This is how a user with a real robot feeds fjoin's perception: run PoseNet, MoveNet or any
COCO-keypoint model on the camera images, save what it returns as JSON, and read it here.

Formats
-------
tfjs multi-pose JSON (``@tensorflow-models/posenet`` ``estimateMultiplePoses`` and
``@tensorflow-models/pose-detection`` ``estimatePoses``), one frame per file::

    [{"score": 0.81,
      "keypoints": [{"part": "nose", "score": 0.99, "position": {"x": 301.4, "y": 177.7}},
                    ...]},                                             # PoseNet: part, position
     {"score": 0.64, "id": 3,
      "keypoints": [{"name": "nose", "score": 0.97, "x": 120.0, "y": 90.5}, ...]}]  # MoveNet

or the same list wrapped as ``{"poses": [...], "image_size": [width, height]}`` (the wrapper's
``image_size``, or ``width`` and ``height``, are optional). Each pose needs all 17 COCO parts
exactly once, in any order, named in PoseNet's camelCase or COCO's snake_case. A pose's
``id`` (MoveNet's tracker) becomes ``Pose.track_id``; other fields (``box``, ``z``) are ignored.

COCO keypoint JSON, many images per file: a results list
``[{"image_id": 42, "category_id": 1, "keypoints": [x, y, s, ... 17 times], "score": 0.93}]``,
or a ground-truth style ``{"annotations": [...], "images": [{"id", "width", "height"}]}``.
The third number of each triple is a score in [0, 1] or, in ground truth, a visibility flag
(0 unlabelled, 1 labelled but hidden, 2 visible), mapped to a score by
:data:`VISIBILITY_SCORES`. ``third="auto"`` takes the triples as flags when every one is 0, 1
or 2 and some is 2 (a results file scored that way would be meaningless anyway).

Neither format carries the image size, which :class:`Detections` needs: give ``image_size``
(or, for COCO, per-image ``image_sizes``) when the file does not have it.

Any malformed input - wrong counts, NaN or infinite numbers, scores outside [0, 1], unknown
or repeated part names, missing fields, wrong types - raises :class:`PoseFileError`, whose
message names the file, the pose and the field, e.g.
``poses.json: pose 2: keypoints[5].score: 1.3 is outside [0, 1]``.
The writers produce files these readers read back to the same numbers.
:func:`read_keypoints` reads either format, telling them apart by their shape.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from perception.keypoints import (
    COCO_KEYPOINTS,
    KEYPOINT_INDEX,
    N_KEYPOINTS,
    POSENET_PARTS,
    Detections,
    Pose,
)

PathLike = str | Path
ImageId = int | str
TfjsFlavour = Literal["posenet", "movenet"]
ThirdValue = Literal["auto", "score", "visibility"]

# COCO visibility flag -> keypoint score. A labelled-but-hidden joint scores like an occluded
# PoseNet joint (below 0.25, the paper's "Low" band), a visible one like a certain detection.
VISIBILITY_SCORES: dict[int, float] = {0: 0.0, 1: 0.2, 2: 1.0}
COCO_PERSON_CATEGORY = 1


class PoseFileError(ValueError):
    """A pose file (or in-memory pose data) that does not hold what its format says."""


class _Where:
    """Builds error messages that name the file, the pose and the field."""

    def __init__(self, source: str, pose: str = "") -> None:
        self.source = source
        self.pose = pose

    def at(self, pose: str) -> _Where:
        return _Where(self.source, pose)

    def error(self, field: str, problem: str) -> PoseFileError:
        parts = [self.source]
        if self.pose:
            parts.append(self.pose)
        if field:
            parts.append(field)
        return PoseFileError(": ".join(parts) + ": " + problem)


def _number(value: Any, where: _Where, field: str) -> float:
    # bool is an int in Python; a true/false where a coordinate belongs is a broken file.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise where.error(field, f"expected a number, got {type(value).__name__} {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise where.error(field, f"{value!r} is not a finite number")
    return number


def _score(value: Any, where: _Where, field: str) -> float:
    score = _number(value, where, field)
    if not 0.0 <= score <= 1.0:
        raise where.error(field, f"{score!r} is outside [0, 1]")
    return score


def _image_size(value: Any, where: _Where, field: str) -> tuple[int, int]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise where.error(field, f"expected [width, height], got {value!r}")
    width, height = (_number(v, where, field) for v in value)
    if width <= 0 or height <= 0 or width != int(width) or height != int(height):
        raise where.error(field, f"expected positive whole pixel counts, got {value!r}")
    return int(width), int(height)


def _load_json(path: PathLike) -> Any:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PoseFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise PoseFileError(f"{path}: not UTF-8 text (JSON is): {exc.reason}") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise PoseFileError(f"{path}: not valid JSON: {exc}") from exc


def _resolve_size(
    from_file: tuple[int, int] | None, given: tuple[int, int] | None, where: _Where, hint: str
) -> tuple[int, int]:
    if given is not None:
        given = _image_size(list(given), _Where("image_size argument"), "")
    if from_file is not None and given is not None and from_file != given:
        raise where.error("image_size", f"file says {from_file} but image_size={given} was given")
    size = from_file if from_file is not None else given
    if size is None:
        raise where.error("", f"the image size is unknown: {hint}")
    return size


# --------------------------------------------------------------------------- tfjs PoseNet/MoveNet


def parse_tfjs(
    data: Any, image_size: tuple[int, int] | None = None, source: str = "<data>"
) -> Detections:
    """Turn parsed tfjs multi-pose JSON (a list of poses, or ``{"poses": [...]}``) into one
    frame's :class:`Detections`; ``source`` names the data in error messages."""
    where = _Where(source)
    size_in_file: tuple[int, int] | None = None
    if isinstance(data, dict):
        if "poses" not in data:
            raise where.error("poses", "missing: expected a list of poses or {'poses': [...]}")
        if "image_size" in data:
            size_in_file = _image_size(data["image_size"], where, "image_size")
        elif "width" in data or "height" in data:
            size_in_file = _image_size([data.get("width"), data.get("height")], where, "width")
        data = data["poses"]
    if not isinstance(data, list):
        raise where.error("", f"expected a list of poses, got {type(data).__name__}")
    size = _resolve_size(
        size_in_file,
        image_size,
        where,
        "pass image_size=(width, height) or wrap the poses as "
        "{'poses': [...], 'image_size': [width, height]}",
    )
    poses = [_tfjs_pose(pose, where.at(f"pose {i}")) for i, pose in enumerate(data)]
    for i, pose in enumerate(poses):
        _check_in_image(pose, size, where.at(f"pose {i}"))
    return Detections(poses=poses, image_size=size, meta={"source": source})


# [-] how far outside the image (a share of its size) a scored keypoint may lie: estimators
# keep them inside; one far outside means the image size given is not the image's.
OUTSIDE_TOLERANCE = 0.1


def _check_in_image(pose: Pose, size: tuple[int, int], where: _Where) -> None:
    width, height = size
    k = pose.keypoints
    scored = k[:, 2] > 0.0
    off_x = np.maximum(-k[:, 0], k[:, 0] - width) > OUTSIDE_TOLERANCE * width
    off_y = np.maximum(-k[:, 1], k[:, 1] - height) > OUTSIDE_TOLERANCE * height
    outside = np.flatnonzero(scored & (off_x | off_y))
    if outside.size:
        j = int(outside[0])
        raise where.error(
            f"keypoints ({COCO_KEYPOINTS[j]})",
            f"({k[j, 0]:g}, {k[j, 1]:g}) lies outside the {width} x {height} image "
            f"({outside.size} keypoints do): is the image size right?",
        )


def _tfjs_pose(pose: Any, where: _Where) -> Pose:
    if not isinstance(pose, dict):
        raise where.error("", f"expected an object, got {type(pose).__name__}")
    for field in ("score", "keypoints"):
        if field not in pose:
            raise where.error(field, "missing")
    pose_score = _score(pose["score"], where, "score")
    keypoints = pose["keypoints"]
    if not isinstance(keypoints, list):
        raise where.error("keypoints", f"expected a list, got {type(keypoints).__name__}")
    if len(keypoints) != N_KEYPOINTS:
        raise where.error(
            "keypoints", f"expected {N_KEYPOINTS} keypoints (COCO parts), got {len(keypoints)}"
        )
    array = np.full((N_KEYPOINTS, 3), np.nan)
    for j, keypoint in enumerate(keypoints):
        field = f"keypoints[{j}]"
        if not isinstance(keypoint, dict):
            raise where.error(field, f"expected an object, got {type(keypoint).__name__}")
        key = "part" if "part" in keypoint else "name"
        if key not in keypoint:
            raise where.error(f"{field}.part", "missing (PoseNet says 'part', MoveNet 'name')")
        name = keypoint[key]
        if not isinstance(name, str) or name not in KEYPOINT_INDEX:
            raise where.error(
                f"{field}.{key}", f"unknown part {name!r}; known: " + ", ".join(POSENET_PARTS)
            )
        index = KEYPOINT_INDEX[name]
        if not np.isnan(array[index, 2]):
            raise where.error(f"{field}.{key}", f"part {name!r} appears twice")
        if "position" in keypoint:
            position = keypoint["position"]
            if not isinstance(position, dict):
                raise where.error(f"{field}.position", f"expected {{x, y}}, got {position!r}")
            xy_field, xy = f"{field}.position", position
        else:
            xy_field, xy = field, keypoint
        for axis in ("x", "y"):
            if axis not in xy:
                raise where.error(
                    f"{xy_field}.{axis}", "missing (PoseNet gives position.x, MoveNet x)"
                )
        if "score" not in keypoint:
            raise where.error(f"{field}.score", "missing")
        array[index] = (
            _number(xy["x"], where, f"{xy_field}.x"),
            _number(xy["y"], where, f"{xy_field}.y"),
            _score(keypoint["score"], where, f"{field}.score"),
        )
    track_id = -1
    if "id" in pose:
        track = pose["id"]
        if isinstance(track, bool) or not isinstance(track, int):
            raise where.error("id", f"expected an integer track id, got {track!r}")
        track_id = track
    return Pose(keypoints=array, score=pose_score, track_id=track_id)


def read_tfjs(path: PathLike, image_size: tuple[int, int] | None = None) -> Detections:
    """Read one frame of tfjs PoseNet or MoveNet multi-pose JSON from ``path``."""
    return parse_tfjs(_load_json(path), image_size=image_size, source=str(path))


def tfjs_poses(detections: Detections, flavour: TfjsFlavour = "posenet") -> list[dict]:
    """The poses as tfjs JSON objects: PoseNet (``part``, ``position``) or MoveNet
    (``name``, ``x``, ``y``) spelling; a known ``track_id`` is written as ``id``."""
    if flavour not in ("posenet", "movenet"):
        raise ValueError(f"flavour must be 'posenet' or 'movenet', got {flavour!r}")
    out = []
    for i, pose in enumerate(detections.poses):
        _check_writable(pose, f"pose {i}")
        keypoints = []
        for j, (x, y, s) in enumerate(pose.keypoints.tolist()):
            if flavour == "posenet":
                keypoints.append(
                    {"score": s, "part": POSENET_PARTS[j], "position": {"x": x, "y": y}}
                )
            else:
                keypoints.append({"x": x, "y": y, "score": s, "name": COCO_KEYPOINTS[j]})
        entry: dict[str, Any] = {"score": float(pose.score), "keypoints": keypoints}
        if pose.track_id >= 0:
            entry["id"] = int(pose.track_id)
        out.append(entry)
    return out


def write_tfjs(
    path: PathLike,
    detections: Detections,
    flavour: TfjsFlavour = "posenet",
    wrap: bool = True,
) -> None:
    """Write one frame as tfjs JSON; ``wrap`` keeps the image size in a ``{"poses": ...}``
    wrapper, without it the file is the bare list a tfjs app would save."""
    poses = tfjs_poses(detections, flavour)
    data: Any = poses
    if wrap:
        data = {"poses": poses, "image_size": list(detections.image_size)}
    Path(path).write_text(json.dumps(data, allow_nan=False, indent=1) + "\n", encoding="utf-8")


def _check_writable(pose: Pose, name: str) -> None:
    if not np.isfinite(pose.keypoints).all() or not math.isfinite(pose.score):
        raise ValueError(f"{name}: keypoints and score must be finite to be written as JSON")


# --------------------------------------------------------------------------- COCO keypoints


def parse_coco(
    data: Any,
    image_size: tuple[int, int] | None = None,
    image_sizes: Mapping[ImageId, tuple[int, int]] | None = None,
    third: ThirdValue = "auto",
    source: str = "<data>",
) -> dict[ImageId, Detections]:
    """Turn parsed COCO keypoint JSON into one :class:`Detections` per ``image_id``.

    ``data`` is a results list or a ground-truth dict with ``annotations`` (and ``images``
    giving each image's size). Image sizes come from the file's ``images``, else
    ``image_sizes[image_id]``, else ``image_size``. ``third`` says what the third number of
    each triple is; see the module docstring. Images come out in order of ``image_id``.
    """
    where = _Where(source)
    if third not in ("auto", "score", "visibility"):
        raise ValueError(f"third must be 'auto', 'score' or 'visibility', got {third!r}")
    sizes: dict[ImageId, tuple[int, int]] = {}
    ground_truth = isinstance(data, dict)
    if ground_truth:
        if "annotations" not in data:
            raise where.error(
                "annotations", "missing: expected a results list or a dict with 'annotations'"
            )
        images = data.get("images", [])
        if not isinstance(images, list):
            raise where.error("images", f"expected a list, got {type(images).__name__}")
        for i, image in enumerate(images):
            image_where = where.at(f"images[{i}]")
            if not isinstance(image, dict):
                raise image_where.error("", "expected an object")
            for field in ("id", "width", "height"):
                if field not in image:
                    raise image_where.error(field, "missing")
            sizes[_image_id(image["id"], image_where)] = _image_size(
                [image["width"], image["height"]], image_where, "width"
            )
        data = data["annotations"]
    if not isinstance(data, list):
        raise where.error("", f"expected a list of keypoint results, got {type(data).__name__}")

    entries = []
    for i, entry in enumerate(data):
        entry_where = where.at(f"result {i}")
        if not isinstance(entry, dict):
            raise entry_where.error("", f"expected an object, got {type(entry).__name__}")
        required = ("image_id", "category_id", "keypoints") + (() if ground_truth else ("score",))
        for field in required:
            if field not in entry:
                raise entry_where.error(field, "missing")
        image_id = _image_id(entry["image_id"], entry_where)
        entry_where = where.at(f"result {i} (image_id {image_id})")
        if entry["category_id"] != COCO_PERSON_CATEGORY or isinstance(entry["category_id"], bool):
            raise entry_where.error(
                "category_id",
                f"keypoints belong to the person category 1, got {entry['category_id']!r}",
            )
        flat = entry["keypoints"]
        if not isinstance(flat, list):
            raise entry_where.error("keypoints", f"expected a list, got {type(flat).__name__}")
        if len(flat) != 3 * N_KEYPOINTS:
            raise entry_where.error(
                "keypoints",
                f"expected {3 * N_KEYPOINTS} numbers ({N_KEYPOINTS} x [x, y, "
                f"score]), got {len(flat)}",
            )
        triples = np.array(
            [_number(v, entry_where, f"keypoints[{j}]") for j, v in enumerate(flat)]
        ).reshape(N_KEYPOINTS, 3)
        entries.append((entry, entry_where, image_id, triples))

    as_flags = third == "visibility"
    if third == "auto" and entries:
        thirds = np.concatenate([t[:, 2] for _, _, _, t in entries])
        as_flags = bool(np.isin(thirds, (0.0, 1.0, 2.0)).all() and (thirds == 2.0).any())

    by_image: dict[ImageId, list[Pose]] = {}
    for entry, entry_where, image_id, triples in entries:
        keypoints = triples.copy()
        for j in range(N_KEYPOINTS):
            field = f"keypoints[{3 * j + 2}] ({COCO_KEYPOINTS[j]} "
            if as_flags:
                if triples[j, 2] not in (0.0, 1.0, 2.0):
                    raise entry_where.error(
                        field + "visibility)", f"{triples[j, 2]!r} is not 0, 1 or 2"
                    )
                keypoints[j, 2] = VISIBILITY_SCORES[int(triples[j, 2])]
            else:
                keypoints[j, 2] = _score(triples[j, 2], entry_where, field + "score)")
        if "score" in entry:
            pose_score = _score(entry["score"], entry_where, "score")
        else:  # ground truth has no score: use the mean keypoint score, as PoseNet does
            pose_score = float(keypoints[:, 2].mean())
        track_id = entry.get("track_id", -1)
        if isinstance(track_id, bool) or not isinstance(track_id, int):
            raise entry_where.error("track_id", f"expected an integer, got {track_id!r}")
        by_image.setdefault(image_id, []).append(
            Pose(keypoints=keypoints, score=pose_score, track_id=track_id)
        )

    out: dict[ImageId, Detections] = {}
    for image_id in sorted(by_image, key=lambda k: (isinstance(k, str), k)):
        given = image_size
        if image_sizes is not None and image_id in image_sizes:
            given = cast("tuple[int, int]", tuple(image_sizes[image_id]))  # checked below
        image_where = where.at(f"image_id {image_id}")
        size = _resolve_size(
            sizes.get(image_id),
            given,
            image_where,
            "pass image_size=(width, height) or image_sizes={image_id: (width, height)}",
        )
        for i, pose in enumerate(by_image[image_id]):
            _check_in_image(pose, size, where.at(f"image_id {image_id}, pose {i}"))
        out[image_id] = Detections(
            poses=by_image[image_id], image_size=size, meta={"source": source, "image_id": image_id}
        )
    return out


def _image_id(value: Any, where: _Where) -> ImageId:
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise where.error("image_id", f"expected an integer or a string, got {value!r}")
    return value


def read_coco(
    path: PathLike,
    image_size: tuple[int, int] | None = None,
    image_sizes: Mapping[ImageId, tuple[int, int]] | None = None,
    third: ThirdValue = "auto",
) -> dict[ImageId, Detections]:
    """Read a COCO keypoint results (or ground-truth) file: one :class:`Detections` per image."""
    return parse_coco(
        _load_json(path),
        image_size=image_size,
        image_sizes=image_sizes,
        third=third,
        source=str(path),
    )


KEYPOINT_FORMATS = ("auto", "tfjs", "coco")


def read_keypoints(
    path: PathLike, image_size: tuple[int, int] | None = None, format: str = "auto"
) -> tuple[str, dict[ImageId, Detections]]:
    """Read a keypoint file of either format: ``(format, {image: Detections})``.

    ``format="auto"`` tells them apart by their shape: COCO is a results list whose entries
    have an ``image_id`` or a ground-truth dict with ``annotations``; anything else is read
    as tfjs, one image, keyed by the file's name.
    """
    if format not in KEYPOINT_FORMATS:
        raise ValueError(
            f"unknown keypoint format {format!r}; known: {', '.join(KEYPOINT_FORMATS)}"
        )
    data = _load_json(path)
    if format == "auto":
        format = "coco" if _looks_like_coco(data) else "tfjs"
    if format == "tfjs":
        return format, {Path(path).name: parse_tfjs(data, image_size=image_size, source=str(path))}
    return format, parse_coco(data, image_size=image_size, source=str(path))


def _looks_like_coco(data: Any) -> bool:
    if isinstance(data, dict):
        return "annotations" in data
    return (
        isinstance(data, list)
        and bool(data)
        and isinstance(data[0], dict)
        and "image_id" in data[0]
    )


def coco_results(detections_by_image: Mapping[ImageId, Detections]) -> list[dict]:
    """The poses as COCO keypoint results (third value = score); a known ``track_id`` is kept."""
    out = []
    for image_id, detections in detections_by_image.items():
        _image_id(image_id, _Where("detections_by_image"))
        for i, pose in enumerate(detections.poses):
            _check_writable(pose, f"image_id {image_id}: pose {i}")
            entry: dict[str, Any] = {
                "image_id": image_id,
                "category_id": COCO_PERSON_CATEGORY,
                "keypoints": pose.keypoints.reshape(-1).tolist(),
                "score": float(pose.score),
            }
            if pose.track_id >= 0:
                entry["track_id"] = int(pose.track_id)
            out.append(entry)
    return out


def write_coco(
    path: PathLike,
    detections_by_image: Mapping[ImageId, Detections],
    with_images: bool = True,
) -> None:
    """Write COCO keypoint JSON. ``with_images`` wraps the results as
    ``{"annotations": [...], "images": [...]}`` so the image sizes survive the round trip;
    without it the file is the bare results list COCO's evaluator reads."""
    results = coco_results(detections_by_image)
    data: Any = results
    if with_images:
        images = [
            {"id": image_id, "width": d.image_size[0], "height": d.image_size[1]}
            for image_id, d in detections_by_image.items()
        ]
        data = {"annotations": results, "images": images}
    Path(path).write_text(json.dumps(data, allow_nan=False) + "\n", encoding="utf-8")
