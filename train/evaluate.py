"""``fjoin evaluate``: seeded joining episodes, the metrics users test against, per formation.

Controllers: ``scripted`` (the socially aware controller on perception's estimates, through
:class:`perception.wrapper.PerceptionObservation`), ``oracle`` (the same controller on ground
truth: the upper bound), ``goto`` (the plain go-to-spot controller on ground truth) and
``ppo`` (a trained policy on perception's estimates, behind the perception options its file
records; the report's ``perception`` gives every option the run used). Episodes cycle
through every formation;
start positions are drawn all round the group (behind it and at the occluded 0-degree views
included) with 0-3 outliers. Everything is seeded: the same command gives the same table.
With ``--json`` the report also lists ``failed_episodes`` (index, seed, formation, whether it
collided or entered the o-space, final position error); ``fjoin demo --seed S --formation F``
replays a ``scripted`` one, frame by frame. ``--out`` gets the trajectory plots, the GIF and
``episodes.csv``, one row per episode (:data:`EPISODE_COLUMNS`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from train.cli import positive_int

CONTROLLERS = ("scripted", "oracle", "goto", "ppo")
RATE_KEYS = ("success_rate", "collision_rate", "ospace_intrusion_rate")
MEDIAN_KEYS = {
    "final_position_error_m_median": "final_position_error",
    "heading_error_deg_median": "heading_error_deg",
    "stopping_distance_error_m_median": "stopping_distance_error",
    "approach_angle_deg_median": "approach_angle_deg",
    "path_length_m_median": "path_length",
    "time_s_median": "time_s",
}
MEAN_KEYS = {"personal_space_violations_mean": "personal_space_violations"}
SHIELD_CHOICES = ("policy", "on", "off")
PERCEIVING = ("scripted", "ppo")  # the controllers that drive on perception's estimates
# The GIF is an overview of a few episodes: every GIF_STRIDE-th step at GIF_SCALE of the
# render's size (full frames of every other step made 137 MB and took 55 s for three).
GIF_STRIDE = 4
GIF_SCALE = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controller", choices=CONTROLLERS, default="scripted", help="(default scripted)"
    )
    parser.add_argument("--episodes", type=positive_int, default=50, help="(default 50)")
    parser.add_argument(
        "--seed", type=int, default=0, help="episode k runs on seed SEED + k (default 0)"
    )
    parser.add_argument(
        "--policy", type=Path, default=None, help="PPO policy file (ppo only; default shipped)"
    )
    parser.add_argument(
        "--shield",
        choices=SHIELD_CHOICES,
        default="policy",
        help="ppo only: run the network behind the clearance shield (controllers.safety) as "
        "its policy file says (policy, the default), always (on), or bare (off)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("fjoin_eval"),
        help="folder for the trajectory plot and the GIF (default fjoin_eval)",
    )
    parser.add_argument(
        "--gif-episodes",
        type=int,
        default=3,
        help="episodes recorded into the GIF (0: none; default 3)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="processes running episodes side by side (same episodes, same figures; default 1)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def make_env(
    controller: str,
    formation: str,
    render: bool = False,
    perception: dict[str, Any] | None = None,
) -> Any:
    """The env (wrapped for perception where the controller needs it) for one formation;
    ``perception``: keyword arguments of the perception wrapper (a policy's own, for ppo)."""
    from gymnasium.wrappers import TimeLimit

    from fjoin_env.env import JoinEnv

    config = {"scene": {"formations": [formation]}, "render": {"ego": render}}
    mode = "rgb_array" if render else None
    if controller in PERCEIVING:
        from perception.wrapper import PerceptionObservation

        return TimeLimit(
            PerceptionObservation(JoinEnv(mode, "ego", config), **(perception or {})), 600
        )
    return TimeLimit(JoinEnv(mode, "oracle", config), 600)


def make_controller(name: str, policy: Path | None = None, shield: bool | None = None) -> Any:
    """The controller ``name``; for ``ppo`` the policy file (the shipped one by default),
    behind the clearance shield as its file says, or as ``shield`` overrides."""
    if name in ("scripted", "oracle"):
        from controllers.scripted import ScriptedJoinController

        return ScriptedJoinController()
    if name == "goto":
        from controllers.goto import GoToSpotController

        return GoToSpotController()
    from controllers.ppo import load_policy

    return load_policy(policy, shield=shield)


def run_episode(env: Any, controller: Any, seed: int, record: bool = False) -> dict[str, Any]:
    obs, info = env.reset(seed=seed)
    state, start = None, np.ones(1, dtype=bool)
    base = env.unwrapped
    frames = [env.render()] if record else []
    done = False
    while not done:
        action, state = controller.predict(
            obs, state=state, episode_start=start, deterministic=True
        )
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, info = env.step(action)
        if record:
            frames.append(env.render())
        done = terminated or truncated
    scene = base.scene
    return {
        "seed": seed,
        "info": {k: v for k, v in info.items() if k not in ("rewards", "ego_frame")},
        "trail": np.array(base.trail_xy),
        "people": scene.positions.copy(),
        "center": scene.target.center.copy(),
        "radius": scene.target.radius,
        "spots": scene.target.spots.copy(),
        "frames": frames,
    }


def summarise(episodes: list[dict[str, Any]]) -> dict[str, float]:
    infos = [e["info"] for e in episodes]
    out: dict[str, float] = {"episodes": len(infos)}
    out["success_rate"] = float(np.mean([i["success"] for i in infos]))
    out["collision_rate"] = float(np.mean([i["collision"] for i in infos]))
    out["ospace_intrusion_rate"] = float(np.mean([i["ospace_intrusion_steps"] > 0 for i in infos]))
    for key, field in MEDIAN_KEYS.items():
        values = [
            float(i[field])
            for i in infos
            if i[field] is not None and math.isfinite(float(i[field]))
        ]
        out[key] = float(np.median(values)) if values else float("nan")
    for key, field in MEAN_KEYS.items():
        out[key] = float(np.mean([i[field] for i in infos]))
    return out


EPISODE_COLUMNS = (
    "episode", "seed", "formation", "success", "collision", "ospace_intrusion_steps",
    "personal_space_violations", "final_position_error", "heading_error_deg",
    "stopping_distance_error", "approach_angle_deg", "path_length", "time_s",
)  # fmt: skip


def write_episodes_csv(
    jobs: list[tuple[int, str, int]], episodes: list[dict[str, Any]], path: Path
) -> Path:
    """One row per episode (``EPISODE_COLUMNS``): what the report's rates and medians are
    made of, for a user to sort, filter or replay (``fjoin demo --seed S --formation F``)."""
    import csv

    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(EPISODE_COLUMNS)
        for (k, formation, _), episode in zip(jobs, episodes, strict=True):
            info = episode["info"]
            row = {"episode": k, "seed": episode["seed"], "formation": formation}
            writer.writerow([row[c] if c in row else info[c] for c in EPISODE_COLUMNS])
    return path


def failure(k: int, formation: str, episode: dict[str, Any]) -> dict[str, Any]:
    """What a user needs to replay a failed episode and see at a glance how it failed."""
    info = episode["info"]
    return {
        "episode": k,
        "seed": episode["seed"],
        "formation": formation,
        "collision": bool(info["collision"]),
        "ospace_intrusion": bool(info["ospace_intrusion_steps"] > 0),
        "final_position_error_m": float(info["final_position_error"]),
    }


def episode_jobs(episodes: int, seed: int) -> list[tuple[int, str, int]]:
    """``(k, formation, seed)`` of each episode: formation ``k mod 6``, seed ``seed + k``."""
    from fjoin_env.formations import FORMATIONS

    return [(k, FORMATIONS[k % len(FORMATIONS)], seed + k) for k in range(episodes)]


def evaluate(
    controller: str,
    episodes: int,
    seed: int,
    policy: Path | None = None,
    record: int = 0,
    show_progress: bool = True,
    workers: int = 1,
    shield: bool | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]], list[dict[str, Any]]]:
    """Run the episodes; return the report, every episode, and the recorded ones.

    Episode ``k`` is formation ``k mod 6`` with seed ``seed + k``, whatever ``workers`` is;
    the first ``record`` episodes are also rendered (in this process) for the GIF.
    ``shield`` (ppo only) overrides the policy file's clearance shield setting.
    """
    from tqdm import tqdm

    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    jobs = episode_jobs(episodes, seed)
    done: dict[int, dict[str, Any]] = {}
    runner = _EpisodeRunner(controller, policy, shield)  # a bad policy file fails here, first
    progress = tqdm(
        total=episodes, desc=f"evaluate {controller}", file=sys.stderr, disable=not show_progress
    )
    recorded_jobs, other_jobs = jobs[:record], jobs[record:]
    for k, formation, episode_seed in recorded_jobs:
        done[k] = runner.run(formation, episode_seed, record=True)
        progress.update()
    if workers == 1 or len(other_jobs) < 2:
        for k, formation, episode_seed in other_jobs:
            done[k] = runner.run(formation, episode_seed)
            progress.update()
    else:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(
            workers, initializer=_init_worker, initargs=(controller, policy, shield)
        ) as pool:
            for k, episode in pool.imap_unordered(_run_in_worker, other_jobs):
                done[k] = episode
                progress.update()
    progress.close()
    results: dict[str, list] = defaultdict(list)
    for k, formation, _ in jobs:
        results[formation].append(done[k])
    everything = [done[k] for k, _, _ in jobs]
    report = {
        "controller": controller,
        **({"shield": bool(runner.agent.shield)} if controller == "ppo" else {}),
        **({"perception": runner.options} if runner.options is not None else {}),
        "episodes": episodes,
        "seed": seed,
        "overall": summarise(everything),
        "per_formation": {f: summarise(eps) for f, eps in results.items()},
        "failed_episodes": [
            failure(k, formation, done[k])
            for k, formation, _ in jobs
            if not done[k]["info"]["success"]
        ],
    }
    return report, everything, [done[k] for k, _, _ in recorded_jobs]


class _EpisodeRunner:
    """One controller and an env per formation (and per rendering), built when first needed."""

    def __init__(self, controller: str, policy: Path | None, shield: bool | None) -> None:
        self.controller = controller
        self.agent = make_controller(controller, policy, shield)
        # A policy runs on the perception it was trained behind (its file says which).
        self.perception = getattr(self.agent, "perception", None)
        # Every option of the perception the episodes run behind, checked once, here.
        self.options: dict[str, float | None] | None = None
        if controller in PERCEIVING:
            from perception.wrapper import resolved_options

            try:
                self.options = resolved_options(self.perception)
            except ValueError as err:
                raise ValueError(f"policy {policy or 'shipped'}: {err}") from None
        self.envs: dict[tuple[str, bool], Any] = {}

    def run(self, formation: str, seed: int, record: bool = False) -> dict[str, Any]:
        key = (formation, record)
        if key not in self.envs:
            self.envs[key] = make_env(
                self.controller, formation, render=record, perception=self.perception
            )
        return run_episode(self.envs[key], self.agent, seed, record=record)


_WORKER: _EpisodeRunner | None = None


def _init_worker(controller: str, policy: Path | None, shield: bool | None) -> None:
    global _WORKER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = _EpisodeRunner(controller, policy, shield)


def _run_in_worker(job: tuple[int, str, int]) -> tuple[int, dict[str, Any]]:
    k, formation, seed = job
    assert _WORKER is not None
    return k, _WORKER.run(formation, seed)


def plot_trajectories(episodes: list[dict[str, Any]], path: Path, limit: int = 12) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = episodes[:limit]
    cols = 4
    rows = max(1, math.ceil(len(shown) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, e in zip(axes.ravel(), shown):
        c = e["center"]
        ax.set_axis_on()
        ax.add_patch(plt.Circle(c, e["radius"], color="tab:orange", alpha=0.2))
        ax.scatter(e["people"][:, 0], e["people"][:, 1], s=30, c="0.3")
        ax.scatter(e["spots"][:, 0], e["spots"][:, 1], marker="*", s=120, c="tab:green")
        ax.plot(e["trail"][:, 0], e["trail"][:, 1], c="tab:blue", lw=1.2)
        ax.scatter(*e["trail"][0], c="tab:blue", marker="o", s=20)
        outcome = (
            "ok" if e["info"]["success"] else ("collision" if e["info"]["collision"] else "timeout")
        )
        ax.set_title(f"{e['info']['formation']} seed {e['seed']}: {outcome}", fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def print_table(report: dict[str, Any]) -> None:
    cols = [
        "success_rate",
        "collision_rate",
        "ospace_intrusion_rate",
        "personal_space_violations_mean",
        *MEDIAN_KEYS,
    ]
    short = {
        "success_rate": "success",
        "collision_rate": "collide",
        "ospace_intrusion_rate": "o-space",
        "personal_space_violations_mean": "pers.sp",
        "final_position_error_m_median": "pos_err",
        "heading_error_deg_median": "head_err",
        "stopping_distance_error_m_median": "stop_err",
        "approach_angle_deg_median": "appr_deg",
        "path_length_m_median": "path_m",
        "time_s_median": "time_s",
    }
    if "perception" in report:
        options = ", ".join(f"{k}={v}" for k, v in report["perception"].items())
        print(f"perception: {options}")
    print(f"{'formation':<14}{'n':>4}" + "".join(f"{short[c]:>10}" for c in cols))
    rows = list(report["per_formation"].items()) + [("overall", report["overall"])]
    for name, stats in rows:
        print(f"{name:<14}{stats['episodes']:>4}" + "".join(f"{stats[c]:>10.3f}" for c in cols))


def _gif_frame(frame: np.ndarray) -> np.ndarray:
    import cv2

    h, w = frame.shape[:2]
    size = (max(1, round(w * GIF_SCALE)), max(1, round(h * GIF_SCALE)))
    return cv2.resize(frame, size, interpolation=cv2.INTER_AREA)


def run(args: argparse.Namespace) -> int:
    import imageio.v3 as iio

    if args.gif_episodes < 0:
        raise SystemExit("--gif-episodes must be 0 (no GIF) or more")
    record = args.gif_episodes
    if args.shield != "policy" and args.controller != "ppo":
        raise SystemExit("--shield applies to --controller ppo only")
    if args.policy is not None and args.controller != "ppo":
        raise SystemExit("--policy applies to --controller ppo only")
    shield = None if args.shield == "policy" else args.shield == "on"
    report, episodes, recorded = evaluate(
        args.controller,
        args.episodes,
        args.seed,
        args.policy,
        record,
        workers=args.workers,
        shield=shield,
    )
    files = {"trajectories": str(plot_trajectories(episodes, args.out / "trajectories.png"))}
    jobs = episode_jobs(args.episodes, args.seed)
    files["episodes"] = str(write_episodes_csv(jobs, episodes, args.out / "episodes.csv"))
    if recorded:
        frames = [_gif_frame(f) for e in recorded for f in e["frames"][::GIF_STRIDE]]
        gif = args.out / "episodes.gif"
        iio.imwrite(gif, np.stack(frames), duration=100 * GIF_STRIDE, loop=0)
        files["gif"] = str(gif)
    report["files"] = files
    if args.json:
        print(json.dumps(report))
    else:
        print_table(report)
        for name, path in files.items():
            print(f"wrote {name}: {path}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fjoin evaluate")
    add_arguments(parser)
    return run(parser.parse_args(argv))
