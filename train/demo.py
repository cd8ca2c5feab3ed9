"""``fjoin demo``: the main job. One seeded joining episode of the socially aware controller,
saved as a GIF (top-down view beside the robot's ego view with the detected skeletons, the
perceived group, formation and viewing angle), and its joining metrics.

Perception runs on every frame and is drawn in magenta. ``--drive`` says what the controller
acts on: ``perception`` (the default: the Perceiver's estimates, through
:class:`perception.wrapper.PerceptionObservation`, as on a real robot) or ``oracle`` (ground
truth, the upper bound). ``--ego`` also saves a
PNG of the first ego frame with the detected skeletons and their scores; ``--scene FILE:FRAME``
joins a recorded group.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from train.cli import positive_int

METRIC_KEYS = (
    "success", "collision", "final_position_error", "heading_error_deg", "stopping_distance",
    "stopping_distance_error", "approach_angle_deg", "ospace_intrusion_steps",
    "personal_space_violations", "min_distance_to_people", "path_length", "time_s", "formation",
    "viewing_angle_bin",
)  # fmt: skip
PERCEIVED = (200, 40, 200)  # RGB of what perception believes, in the pictures
PANEL_HEIGHT = 300  # [px] of each GIF frame
GIF_STRIDE = 3  # env steps per GIF frame


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=7, help="episode seed (default 7)")
    parser.add_argument(
        "--formation",
        default=None,
        help="only this formation (face-to-face, side-by-side, L-shaped, ...)",
    )
    parser.add_argument(
        "--drive",
        choices=("oracle", "perception"),
        default="perception",
        help="what the controller acts on (default perception; oracle: ground truth)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("fjoin_demo.gif"),
        help="GIF to write (default fjoin_demo.gif)",
    )
    parser.add_argument(
        "--ego",
        action="store_true",
        help="also save a PNG of the first ego frame with detected skeletons",
    )
    parser.add_argument(
        "--scene",
        default=None,
        metavar="FILE:FRAME",
        help="a recorded frame (shared groups schema) instead of a generated scene",
    )
    parser.add_argument(
        "--max-steps", type=positive_int, default=600, help="episode length limit (default 600)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def episode_config(args: argparse.Namespace) -> dict[str, Any]:
    config: dict[str, Any] = {"scene": {}}
    if args.formation:
        config["scene"]["formations"] = [args.formation]
    if args.scene:
        path, _, frame = args.scene.rpartition(":")
        if not path or not frame.lstrip("-").isdigit():
            raise SystemExit(f"--scene takes FILE:FRAME (a frame number), got {args.scene!r}")
        if not Path(path).is_file():
            what = "a folder, not a file" if Path(path).is_dir() else "no such file"
            raise SystemExit(f"--scene: {path!r} is {what}")
        if args.formation:
            raise SystemExit("--scene and --formation exclude each other: a frame has its groups")
        config["scene"]["recorded"] = {"path": path, "frame": int(frame)}
    return config


def run(args: argparse.Namespace) -> int:
    import cv2
    import imageio.v3 as iio

    from controllers.scripted import ScriptedJoinController
    from fjoin_env.env import JoinEnv
    from perception.draw import draw_detections
    from perception.wrapper import PerceptionObservation

    base = JoinEnv(render_mode="rgb_array", observation="ego", config=episode_config(args))
    env = PerceptionObservation(base)
    controller = ScriptedJoinController()
    obs, info = env.reset(seed=args.seed)
    state = None
    frames = []
    ego_png = None
    for step in range(args.max_steps + 1):
        drive_on = base.oracle_vector() if args.drive == "oracle" else obs
        frames.append(compose(base, env, info))
        if args.ego and ego_png is None:
            ego_png = args.out.with_name(args.out.stem + "_ego.png")
            estimate = env.last_estimate
            assert estimate is not None  # reset() and every step perceive a frame
            picture = draw_detections(info["ego_frame"].rgb, estimate.detections)
            ego_png.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(ego_png), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
        if step == args.max_steps:
            break
        action, state = controller.predict(drive_on, state, deterministic=True)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            frames.append(compose(base, env, info))
            break
    args.out.parent.mkdir(parents=True, exist_ok=True)
    # Every third frame (0.3 s apart) keeps the GIF small; the last frame is always in.
    shown = frames[::GIF_STRIDE] + ([frames[-1]] if (len(frames) - 1) % GIF_STRIDE else [])
    iio.imwrite(args.out, np.stack(shown), duration=100 * GIF_STRIDE, loop=0)
    metrics = {k: _plain(info[k]) for k in METRIC_KEYS}
    metrics.update(gif=str(args.out), steps=base.steps, driven_on=args.drive, seed=args.seed)
    if ego_png is not None:
        metrics["ego_png"] = str(ego_png)
    if args.json:
        print(json.dumps(metrics))
    else:
        width = max(map(len, metrics))
        for key, value in metrics.items():
            text = f"{value:.3f}" if isinstance(value, float) else value
            print(f"{key:<{width}}  {text}")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def compose(base: Any, wrapper: Any, info: dict[str, Any]) -> np.ndarray:
    """Top-down view (with perception's spot and centre) beside the annotated ego view."""
    import cv2

    from perception.draw import draw_detections

    top = base.render()
    _draw_perceived(top, base, wrapper)
    estimate = wrapper.last_estimate
    ego = draw_detections(info["ego_frame"].rgb, estimate.detections, legend=False)
    g = estimate.target_group
    members = set(g.members) if g is not None else set()
    for i, person in enumerate(estimate.people):
        kp = person.pose.keypoints
        ok = np.isfinite(kp).all(axis=1) & (kp[:, 2] > 0.3)
        if not ok.any():
            continue
        lo, hi = kp[ok, :2].min(axis=0).astype(int), kp[ok, :2].max(axis=0).astype(int)
        colour = PERCEIVED if i in members else (150, 150, 150)
        cv2.rectangle(ego, tuple(lo - 6), tuple(hi + 6), colour, 2)
    tracked = wrapper.last_group
    lines = [
        "frame: no group in view"
        if g is None
        else f"frame: {g.formation}  view {g.view_bin:+d} deg  conf {g.formation_confidence:.2f}",
        "tracked: no group yet"
        if tracked is None
        else f"tracked: {tracked.formation}  view {tracked.view_bin:+d} deg",
    ]
    for row, text in enumerate(lines):
        at = (10, 28 + 30 * row)
        cv2.putText(ego, text, at, cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 3, cv2.LINE_AA)
        cv2.putText(ego, text, at, cv2.FONT_HERSHEY_SIMPLEX, 0.7, PERCEIVED, 2, cv2.LINE_AA)
    h = PANEL_HEIGHT
    top = cv2.resize(top, (h, h), interpolation=cv2.INTER_AREA)
    ego = cv2.resize(
        ego, (int(round(ego.shape[1] * h / ego.shape[0])), h), interpolation=cv2.INTER_AREA
    )
    return np.concatenate([top, ego], axis=1)


def _draw_perceived(image: np.ndarray, base: Any, wrapper: Any) -> None:
    """Perception's spot and o-space centre (odometry frame) drawn onto the top-down view."""
    import cv2

    if wrapper.spot is None or wrapper.target_center is None:
        return
    x0, y0, yaw0 = base.start_pose
    c, s = math.cos(yaw0), math.sin(yaw0)
    w, h = base.scene.room_size
    size = image.shape[0]
    margin = 0.4
    scale = (size - 1) / (max(w, h) + 2 * margin)

    def px(p: np.ndarray) -> tuple[int, int]:
        x, y = x0 + c * p[0] - s * p[1], y0 + s * p[0] + c * p[1]
        return int(round((x + margin) * scale)), int(round((h + margin - y) * scale))

    cv2.drawMarker(image, px(wrapper.target_center), PERCEIVED, cv2.MARKER_TILTED_CROSS, 12, 2)
    cv2.circle(image, px(wrapper.spot), 6, PERCEIVED, 2, cv2.LINE_AA)


def _plain(value: Any) -> Any:
    if isinstance(value, (np.floating, float)):
        return None if math.isnan(float(value)) else float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fjoin demo")
    add_arguments(parser)
    return run(parser.parse_args(argv))
