"""``fjoin bench``: speed of the simulation (and, where present, rendering and perception).

Each figure is measured here, on one core, and printed; nothing is asserted. Threads are
pinned to one before numpy or OpenCV start their pools.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from train.cli import positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--steps", type=positive_int, default=20000, help="env steps per measurement"
    )
    parser.add_argument(
        "--frames", type=positive_int, default=1000, help="frames per camera measurement"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def env_steps_per_s(config: dict[str, Any], steps: int, seed: int = 0) -> float:
    """Env steps per second with random actions, resets included (TimeLimit of 600 steps)."""
    from fjoin_env.env import JoinEnv

    env = JoinEnv(config=config)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (steps, 2)).astype(np.float32)
    env.reset(seed=seed)
    in_episode = 0
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, _, _ = env.step(actions[i])
        in_episode += 1
        if terminated or in_episode >= 600:
            env.reset()
            in_episode = 0
    return steps / (time.perf_counter() - start)


def _five_people_frames(n: int, seed: int = 0):
    """Scenes of five people (a triangle, two outliers) seen by the robot's camera."""
    from fjoin_env.camera import EgoCamera
    from fjoin_env.config import default_config, merge_config, validate_config
    from fjoin_env.scene import build_scene

    cfg = validate_config(
        merge_config(
            default_config(),
            {
                "scene": {
                    "formations": ["triangle"],
                    "outliers": [2, 2],
                    "outlier_kinds": ["alone", "near_group"],
                    "clutter": [1, 1],
                }
            },
        )
    )
    rng = np.random.default_rng(seed)
    scenes = [build_scene(cfg, rng) for _ in range(n)]
    return EgoCamera(cfg["camera"]), scenes, rng


def render_detect_fps(frames: int) -> float:
    """RGB + depth + instances rendered and keypoints detected, 640 x 480, 5 people."""
    from perception.detector import KeypointDetector

    camera, scenes, rng = _five_people_frames(50)
    detector = KeypointDetector()
    start = time.perf_counter()
    for i in range(frames):
        scene = scenes[i % len(scenes)]
        frame = camera.render(scene, tuple(scene.robot_start), 0.1 * i, rng)
        detector.detect(frame, rng)
    return frames / (time.perf_counter() - start)


def env_ego_steps_per_s(steps: int) -> float:
    """Env steps per second with the ego observation (render every step), random actions."""
    from fjoin_env.env import JoinEnv

    env = JoinEnv(
        observation="ego", config={"scene": {"formations": ["triangle"], "outliers": [2, 2]}}
    )
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated:
            env.reset()
    return steps / (time.perf_counter() - start)


def perception_latency_ms(frames: int) -> tuple[float, float]:
    """The Perceiver's time per frame from keypoints to scene estimate: p50 and p99 [ms]."""
    from perception.detector import KeypointDetector
    from perception.ground import CameraMount
    from perception.perceiver import Perceiver

    camera, scenes, rng = _five_people_frames(50)
    detector = KeypointDetector()
    inputs = []
    for i, scene in enumerate(scenes):
        frame = camera.render(scene, tuple(scene.robot_start), 0.1 * i, rng)
        inputs.append((detector.detect(frame, rng), frame.depth))
    perceiver = Perceiver(camera.intrinsics, CameraMount.from_camera_config(camera.config))
    times = []
    for i in range(frames):
        detections, depth = inputs[i % len(inputs)]
        start = time.perf_counter()
        perceiver.from_detections(detections, depth)
        times.append(time.perf_counter() - start)
    return float(np.percentile(times, 50) * 1e3), float(np.percentile(times, 99) * 1e3)


BENCHMARKS: dict[str, Callable[[argparse.Namespace], float]] = {
    "env_oracle_steps_per_s": lambda a: env_steps_per_s(
        {"scene": {"n_groups": [1, 1], "formations": ["triangle"], "outliers": [2, 2]}}, a.steps
    ),
    "env_oracle_10people_steps_per_s": lambda a: env_steps_per_s(
        {"scene": {"n_groups": [2, 2], "formations": ["triangle"], "outliers": [4, 4],
                   "clutter": [2, 2]}, "room": {"size": [14.0, 14.0]}}, a.steps
    ),
}  # fmt: skip


def run(args: argparse.Namespace) -> int:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    import cv2

    cv2.setNumThreads(1)  # one core, as every figure here is quoted
    results: dict[str, float] = {}
    for name, bench in BENCHMARKS.items():
        print(f"measuring {name} ...", file=sys.stderr)
        results[name] = round(bench(args), 1)
    print("measuring render_detect_fps ...", file=sys.stderr)
    results["render_detect_fps"] = round(render_detect_fps(args.frames), 1)
    print("measuring env_ego_steps_per_s ...", file=sys.stderr)
    results["env_ego_steps_per_s"] = round(env_ego_steps_per_s(args.frames), 1)
    print("measuring perception_ms ...", file=sys.stderr)
    p50, p99 = perception_latency_ms(args.frames)
    results["perception_ms_p50"] = round(p50, 3)
    results["perception_ms_p99"] = round(p99, 3)
    if args.json:
        print(json.dumps(results))
    else:
        for name, value in results.items():
            print(
                f"{name:<36} {value:>12,.3f}"
                if name.endswith(("_p50", "_p99"))
                else f"{name:<36} {value:>12,.1f}"
            )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fjoin bench")
    add_arguments(parser)
    return run(parser.parse_args(argv))
