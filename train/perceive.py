"""``fjoin perceive``: a real pose estimator's keypoints in, the scene estimate out.

For a robot builder with a camera and PoseNet, MoveNet or any COCO-keypoint model: save
what the model returns for one image as JSON (``perception.pose_io`` lists the formats) and

    fjoin perceive poses.json --image-size 640 480 --hfov-deg 69 --camera-height 1.2 --pitch-deg 6

prints what the Perceiver makes of it, in the robot frame (x forward, y left, metres): each
person's ground position, facing and confidence, every group found with its formation,
viewing angle, o-space centre and joining spots, and the group of interest. The camera is a
pinhole with its principal point at the image centre and square pixels unless
``--intrinsics FX FY CX CY`` says otherwise; the defaults are the simulated camera's. ``--depth
FILE.npy`` adds an aligned depth image as an RGB-D camera gives it (metres, or sensor units
with ``--depth-scale``; 0 or NaN where there is no return). A COCO file with several
images gives one estimate per image (``--image-id`` picks one). The formation and viewing
angle come from the paper's SVMs on images of the size they were trained on (640 x 480), from
the estimated geometry otherwise (``methods`` in the JSON says which).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from train.cli import positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", metavar="FILE", help="keypoint JSON (tfjs multi-pose or COCO)")
    parser.add_argument(
        "--format", choices=("auto", "tfjs", "coco"), default="auto", help="(default auto)"
    )
    parser.add_argument(
        "--image-size",
        type=positive_int,
        nargs=2,
        metavar=("W", "H"),
        help="[px] the image's size; needed unless the file gives it (a bare tfjs list or "
        "COCO results list does not)",
    )
    lens = parser.add_mutually_exclusive_group()
    lens.add_argument(
        "--hfov-deg",
        type=float,
        default=69.0,
        help="[deg] horizontal field of view, square pixels, principal point at the image "
        "centre (default 69)",
    )
    lens.add_argument(
        "--intrinsics",
        type=float,
        nargs=4,
        metavar=("FX", "FY", "CX", "CY"),
        help="[px] pinhole intrinsics instead of --hfov-deg",
    )
    parser.add_argument(
        "--camera-height", type=float, default=1.2, help="[m] above the floor (default 1.2)"
    )
    parser.add_argument(
        "--camera-forward",
        type=float,
        default=0.0,
        help="[m] ahead of the robot's centre (default 0)",
    )
    parser.add_argument(
        "--pitch-deg",
        type=float,
        default=6.0,
        help="[deg] downward tilt (default 6; the defaults are the simulated camera's)",
    )
    parser.add_argument(
        "--depth",
        metavar="FILE.npy",
        help="aligned depth image, H x W: metres, or sensor units with --depth-scale; "
        "0 or NaN where there is no return",
    )
    parser.add_argument(
        "--depth-scale",
        type=float,
        metavar="M",
        help="metres per depth unit (0.001 for a RealSense's millimetres); needed for "
        "integer depth",
    )
    parser.add_argument("--image-id", help="the COCO image to read (default: every one)")
    parser.add_argument(
        "--target",
        default="nearest",
        help="group of interest: 'nearest' (default) or X,Y [m] in the robot frame "
        "(x forward, y left; write --target=-3,0 for a negative x)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from perception import pose_io
    from perception.perceiver import Perceiver

    path = Path(args.path)
    size = tuple(args.image_size) if args.image_size else None
    mount = _mount(args)
    target = _parse_target(args.target)
    try:
        kind, frames = pose_io.read_keypoints(path, image_size=size, format=args.format)
    except pose_io.PoseFileError as err:
        message = str(err)
        if "the image size is unknown" in message:
            head = message.split(": the image size is unknown")[0]
            message = f"{head}: the image size is unknown: give --image-size W H"
        raise pose_io.PoseFileError(message) from None
    if args.image_id is not None:
        if kind != "coco":
            raise ValueError("--image-id is for COCO files; a tfjs file holds one image")
        frames = {k: v for k, v in frames.items() if str(k) == args.image_id}
        if not frames:
            raise ValueError(f"{path}: no image {args.image_id!r} with poses in it")
    if not frames:
        raise ValueError(
            f"{path}: no poses in it (a COCO results list names its images by their poses)"
        )
    depth = None
    if args.depth:
        if len(frames) > 1:
            raise ValueError("--depth is one image: pick the image it belongs to with --image-id")
        depth = _load_depth(args.depth, args.depth_scale, next(iter(frames.values())).image_size)
    elif args.depth_scale is not None:
        raise ValueError("--depth-scale is for --depth")
    perceivers: dict[tuple[int, int], Perceiver] = {}
    report = {}
    for image, detections in frames.items():
        w, h = detections.image_size
        if (w, h) not in perceivers:
            perceivers[(w, h)] = Perceiver(_intrinsics(args, w, h), mount, target=target)
        estimate = perceivers[(w, h)].from_detections(detections, depth)
        report[str(image)] = describe_estimate(estimate)
    if args.json:
        print(json.dumps({"source": str(path), "format": kind, "images": report}))
    else:
        for image, described in report.items():
            print(format_estimate(image, described))
    return 0


def _mount(args: argparse.Namespace) -> Any:
    from perception.ground import CameraMount

    if not (math.isfinite(args.camera_height) and args.camera_height > 0):
        raise ValueError(f"--camera-height must be a height > 0 m, got {args.camera_height}")
    if not math.isfinite(args.camera_forward):
        raise ValueError(f"--camera-forward must be finite, got {args.camera_forward}")
    if not (math.isfinite(args.pitch_deg) and -90.0 < args.pitch_deg < 90.0):
        raise ValueError(f"--pitch-deg must be between -90 and 90, got {args.pitch_deg}")
    return CameraMount(args.camera_height, args.camera_forward, math.radians(args.pitch_deg))


def _parse_target(text: str) -> str | tuple[float, float]:
    if text == "nearest":
        return text
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--target takes 'nearest' or X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"--target must be finite, got {text!r}")
    return (x, y)


def _intrinsics(args: argparse.Namespace, width: int, height: int) -> Any:
    from fjoin_env.frames import CameraIntrinsics

    if args.intrinsics is not None:
        fx, fy, cx, cy = args.intrinsics
        if not all(math.isfinite(v) for v in args.intrinsics) or not (fx > 0 and fy > 0):
            raise ValueError(f"--intrinsics: FX and FY must be > 0 and all finite, got {fx, fy}")
        if not (0.0 <= cx <= width and 0.0 <= cy <= height):
            raise ValueError(
                f"--intrinsics: the principal point ({cx:g}, {cy:g}) lies outside the "
                f"{width} x {height} image"
            )
        return CameraIntrinsics(fx, fy, cx, cy, width, height)
    if not (math.isfinite(args.hfov_deg) and 0.0 < args.hfov_deg < 180.0):
        raise ValueError(f"--hfov-deg must be between 0 and 180, got {args.hfov_deg}")
    fx = (width / 2.0) / math.tan(math.radians(args.hfov_deg) / 2.0)
    return CameraIntrinsics(fx, fx, width / 2.0, height / 2.0, width, height)


def _load_depth(path: str, scale: float | None, image_size: tuple[int, int]) -> np.ndarray:
    """The depth image in metres, 0 where there is no return."""
    try:
        depth = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise ValueError(f"--depth {path}: not readable as a numpy .npy array ({err})") from None
    if not isinstance(depth, np.ndarray):
        raise ValueError(f"--depth {path}: an .npz archive; save the one image with np.save")
    width, height = image_size
    if depth.shape != (height, width):
        raise ValueError(
            f"--depth {path}: {depth.shape} but the poses' image is {height} x {width} (H x W)"
        )
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"--depth-scale must be > 0, got {scale}")
    if np.issubdtype(depth.dtype, np.integer) and not np.issubdtype(depth.dtype, np.bool_):
        if scale is None:
            raise ValueError(
                f"--depth {path}: integer depth ({depth.dtype}) needs --depth-scale, the metres "
                "per unit (0.001 for millimetres)"
            )
    elif not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"--depth {path}: expected numbers, got dtype {depth.dtype}")
    metres = depth.astype(np.float64) * (1.0 if scale is None else scale)
    if (metres < 0).any() or np.isinf(metres).any():
        raise ValueError(f"--depth {path}: negative or infinite depth; 0 marks no return")
    return np.nan_to_num(metres, nan=0.0).astype(np.float32)


def describe_estimate(estimate: Any) -> dict[str, Any]:
    """A :class:`~perception.perceiver.SceneEstimate` as plain JSON-ready values."""

    def r(v: float, digits: int = 3) -> float:
        return round(float(v), digits)

    people = [
        {
            "x": r(p.position[0]),
            "y": r(p.position[1]),
            "yaw_deg": r(math.degrees(p.yaw), 1),
            "confidence": r(p.confidence),
            "position_from": p.source,
        }
        for p in estimate.people
    ]
    groups = [
        {
            "members": [int(m) for m in g.members],
            "formation": g.formation,
            "formation_confidence": r(g.formation_confidence),
            "view_angle_deg": r(g.view_angle, 1),
            "view_bin_deg": int(g.view_bin),
            "center": [r(v) for v in g.center],
            "radius": r(g.radius),
            "spots": [
                {"x": r(s[0]), "y": r(s[1]), "heading_deg": r(math.degrees(s[2]), 1)}
                for s in g.spots
            ],
            "confidence": r(g.confidence),
            "methods": dict(g.methods),
        }
        for g in estimate.groups
    ]
    return {
        "people": people,
        "groups": groups,
        "outliers": [int(i) for i in estimate.outliers],
        "target": estimate.target,
    }


def format_estimate(image: str, described: dict[str, Any]) -> str:
    """The human-readable table of one image's estimate (robot frame: x forward, y left)."""
    people, groups = described["people"], described["groups"]
    lines = [f"{image}: {_count(len(people), 'person', 'people')}, {_count(len(groups), 'group')}"]
    if people:
        lines.append("  person   x [m]   y [m]  facing [deg]  confidence  position from")
    for i, p in enumerate(people):
        lines.append(
            f"  {i:>6} {p['x']:>7.2f} {p['y']:>7.2f} {p['yaw_deg']:>13.0f} {p['confidence']:>11.2f}"
            f"  {p['position_from']}"
        )
    for k, g in enumerate(groups):
        mark = "*" if k == described["target"] else " "
        spots = "; ".join(
            f"({s['x']:.2f}, {s['y']:.2f}) facing {s['heading_deg']:.0f} deg" for s in g["spots"]
        )
        lines.append(
            f" {mark}group {k}: members {g['members']}, {g['formation']} "
            f"(formation confidence {g['formation_confidence']:.2f}), viewed from "
            f"{g['view_angle_deg']:+.0f} deg (bin {g['view_bin_deg']:+d}), o-space centre "
            f"({g['center'][0]:.2f}, {g['center'][1]:.2f}), joining {spots}"
        )
    if described["target"] is not None:
        lines.append("  * the group of interest")
    if described["outliers"]:
        lines.append(f"  outliers: {described['outliers']}")
    lines.append("  (robot frame: x forward, y left, metres; facings from +x, counter-clockwise)")
    return "\n".join(lines)


def _count(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else (many or one + 's')}"
