"""``fjoin train ppo``: train a stable-baselines3 PPO joining policy on perception, export it.

The policy is an SB3 ``MlpPolicy`` on the 65-float vector of :mod:`fjoin_env.observation`
as :class:`perception.wrapper.PerceptionObservation` fills it from the ego camera (config
``observation: "perception"``; ``"oracle"`` trains on ground truth instead). The network
sees ``frame_stack`` observations (gymnasium's ``FrameStackObservation``; the latest, or
frames spaced out to reach further back, :func:`controllers.ppo.frame_lags`), because the
controller it learns from keeps memory (which way round it goes, whether it has arrived),
each as :func:`controllers.ppo.frame_features` (``features``: the scaled vector, plus the
distance and bearing of what it locates). On perception, the wrapper's options
(config ``perception``, over its defaults) are written in full into the policy file, and
``fjoin evaluate`` runs the policy behind the same. Every stage is configured in
``train/configs/ppo.json``:

1. **Demonstrations.** The :class:`Teacher` (the scripted controller, its last centimetres
   simplified) drives on the very observation the policy will see, with bursts of noise on
   the executed actions so the data hold recoveries; its own (undisturbed) actions are the
   labels the actor regresses onto. With ``fit.mirror`` every episode also enters the data
   as its mirror image (left and right swapped, :func:`mirror_observations`): the scripted
   controller is mirror-symmetric, so the labels stay true, and the network no longer
   learns to favour one side. With ``features: "polar_handed"`` the network is told which
   of the two it sees, so that where the world is its own mirror image it can still turn
   the way the expert does; with ``fit.loss: "l1"`` it learns the median of the expert's
   actions rather than their mean, which is one of the ways it turns where its memory,
   unseen by the network, decides the way.
2. **DAgger.** For ``dagger.rounds`` rounds the network drives (the teacher's action is
   taken instead with a probability that shrinks round by round), the teacher labels every
   state the network visits (it runs alongside on the same observations, so its memory
   follows the network's path), and the network is refitted on everything so far. These
   episodes are fresh seeds, so each round's success rate measures the network of the round
   before honestly.
3. **PPO** (vectorized seeded envs, a tqdm bar on stderr, CSV and TensorBoard logs and
   checkpoints in ``--out``) from there on the env's own named rewards (weights in
   ``env_config.rewards``), after the critic is fitted to the demonstrations' returns, with
   a small learning rate, a KL limit and small action noise, so it refines the imitation
   rather than unlearning it.

Perception steps cost milliseconds (ego render and perceiver), so episodes run in
``n_envs`` worker processes (each with its own env, built once). The network after DAgger
and every PPO evaluation point are scored on the same ``validation`` episodes; the best is
exported. Seeds: training episodes are numbered from ``seed``, validation episodes from
``validation.seed``; both stay clear of ``fjoin evaluate``'s seeds 0..199.

The result is written as ``OUT/ppo_join.json`` + ``OUT/ppo_join.npz`` (the format of
:mod:`controllers.ppo`); copy both into ``controllers/policies/`` to ship it. torch and SB3 are
imported inside functions only.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import multiprocessing
import os
import resource
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

from controllers.ppo import frame_lags, history_rows
from fjoin_env import observation as O

if TYPE_CHECKING:
    from fjoin_env.env import JoinEnv

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "ppo.json"
EPISODE_STEPS = 600  # the registration's time limit
PERTURB_STEPS = (3, 10)  # length of a burst of action noise in the demonstrations, steps
OBSERVATIONS = ("perception", "oracle")
# Where the clearance shield (controllers.safety) sits: nowhere; only in front of the exported
# policy (trained bare, run behind it); or in training too (DAgger, validation, PPO).
SHIELD_MODES = ("off", "run", "train")
FIT_LOSSES = ("mse", "l1")  # the imitation regresses the mean or the median action


# -- configuration ---------------------------------------------------------------------------
def load_config(path: str | Path | None = None) -> dict[str, Any]:
    """The defaults of ``train/configs/ppo.json`` with ``path``'s (partial) values merged in."""
    config = json.loads(DEFAULT_CONFIG.read_text())
    if path is None:
        return config
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PPO config not found: {path}")
    try:
        override = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"PPO config {path} is not valid JSON: {err}") from None
    return _merge(config, override, "")


def _merge(base: dict[str, Any], override: dict[str, Any], where: str) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in override.items():
        name = f"{where}.{key}" if where else key
        if key == "env_config":
            out[key] = value  # checked by the env's own merge_config
        elif key == "perception" and not where:
            if not isinstance(value, dict):
                raise ValueError(
                    f"PPO config key {name!r} takes a dict, got {type(value).__name__}"
                )
            out[key] = {**out[key], **value}  # checked by check_config, as the wrapper takes it
        elif key not in out:
            raise KeyError(f"unknown PPO config key {name!r}; known: {', '.join(sorted(out))}")
        elif isinstance(out[key], dict) and key != "_doc":
            if not isinstance(value, dict):
                raise ValueError(
                    f"PPO config key {name!r} takes a dict, got {type(value).__name__}"
                )
            out[key] = _merge(out[key], value, name)
        else:
            out[key] = value
    return out


def check_config(config: dict[str, Any]) -> None:
    """Raise a ``ValueError`` naming the first setting that cannot work."""
    from controllers.ppo import ACTIVATIONS, FEATURES
    from perception.wrapper import check_options

    if config["observation"] not in OBSERVATIONS:
        raise ValueError(
            f"config observation must be one of {OBSERVATIONS}, got {config['observation']!r}"
        )
    if config["features"] not in FEATURES:
        raise ValueError(f"config features must be one of {FEATURES}, got {config['features']!r}")
    if config["activation"] not in ACTIVATIONS:
        raise ValueError(
            f"config activation must be one of {ACTIVATIONS}, got {config['activation']!r}"
        )
    try:
        check_options(config["perception"])
    except ValueError as err:
        raise ValueError(f"config perception: {err}") from None
    if config["fit"]["loss"] not in FIT_LOSSES:
        raise ValueError(
            f"config fit.loss must be one of {FIT_LOSSES}, got {config['fit']['loss']!r}"
        )
    if not isinstance(config["teacher"]["detours"], bool):
        raise ValueError(
            f"config teacher.detours must be true or false, got {config['teacher']['detours']!r}"
        )
    if config["shield"] not in SHIELD_MODES:
        raise ValueError(f"config shield must be one of {SHIELD_MODES}, got {config['shield']!r}")
    if config["vec_env"] not in ("dummy", "subproc"):
        raise ValueError(f"config vec_env must be 'dummy' or 'subproc', got {config['vec_env']!r}")
    if int(config["n_envs"]) < 1:
        raise ValueError(f"config n_envs must be at least 1, got {config['n_envs']}")
    try:
        frame_lags(config["frame_stack"])
    except ValueError as err:
        raise ValueError(f"config frame_stack: {err}") from None
    for name, widths in architecture(config).items():
        if not widths or min(widths) < 1:
            raise ValueError(f"config net_arch {name} must list positive widths, got {widths}")
    share = config["dagger"]["expert_share"]
    if not (0.0 <= float(share[0]) <= 1.0 and 0.0 <= float(share[1]) <= 1.0):
        raise ValueError(f"config dagger.expert_share must lie in [0, 1], got {share}")


# -- envs ------------------------------------------------------------------------------------
def features_space(features: str, max_range: float) -> gym.spaces.Box:
    """The space of :func:`controllers.ppo.frame_features` of one observation."""
    from controllers.ppo import N_POINTS, POSITION_SCALE, observation_scale

    space = O.vector_space(max_range)
    low = [space.low * observation_scale()]
    high = [space.high * observation_scale()]
    if features.startswith("polar"):
        far = math.sqrt(2.0) * max_range * POSITION_SCALE
        low.append(np.tile([0.0, -1.0, -1.0], N_POINTS))
        high.append(np.tile([far, 1.0, 1.0], N_POINTS))
    if features == "polar_handed":  # the world as it is (1) or its mirror image (-1)
        low.append(np.array([-1.0]))
        high.append(np.array([1.0]))
    return gym.spaces.Box(
        np.concatenate(low).astype(np.float32), np.concatenate(high).astype(np.float32)
    )


class PolicyFeatures(gym.ObservationWrapper):
    """The raw 65-float vector as the network sees it, :func:`controllers.ppo.frame_features`
    (the numpy policy computes the same itself, so it takes raw observations)."""

    def __init__(self, env: gym.Env, features: str) -> None:
        super().__init__(env)
        self.features = features
        assert isinstance(env.observation_space, gym.spaces.Box)  # the oracle-layout vector
        max_range = float(env.observation_space.high[O.SPOT.start])
        self.observation_space = features_space(features, max_range)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        from controllers.ppo import frame_features

        return frame_features(observation, self.features).astype(np.float32)


class SuccessFlag(gym.Wrapper):
    """Copies ``info["success"]`` to ``info["is_success"]``, which SB3 logs as a rate."""

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["is_success"] = bool(info["success"])
        info.pop("ego_frame", None)  # an image, too big to send between processes each step
        return obs, reward, terminated, truncated, info


def make_base_env(config: dict[str, Any]) -> gym.Env:
    """The env the policy drives, raw 65-float observations: perception in the loop (or the
    oracle vector), with the registration's time limit, as ``fjoin evaluate`` runs it."""
    from gymnasium.wrappers import TimeLimit

    from fjoin_env.env import JoinEnv

    env_config = config.get("env_config") or None
    if config["observation"] == "perception":
        from perception.wrapper import PerceptionObservation

        env: gym.Env = PerceptionObservation(
            JoinEnv(None, "ego", env_config), **config["perception"]
        )
    else:
        env = JoinEnv(None, "oracle", env_config)
    return TimeLimit(SuccessFlag(env), EPISODE_STEPS)


class ShieldedActions(gym.Wrapper):
    """Every action through :func:`controllers.safety.shield_action`, against the raw
    observation it answers: PPO learns behind the shield the exported policy runs behind
    (for PPO the shield is part of the environment; its rollouts keep the network's own
    actions). Used with config ``shield: "train"``."""

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self.last_observation = obs
        self.max_speed = float(cast("JoinEnv", self.env.unwrapped).config["robot"]["max_speed"])
        return obs, info

    def step(self, action: Any):
        from controllers.safety import shield_action

        obs, reward, terminated, truncated, info = self.env.step(
            shield_action(self.last_observation, np.asarray(action), self.max_speed)
        )
        self.last_observation = obs
        return obs, reward, terminated, truncated, info


def make_training_env(config: dict[str, Any]) -> gym.Env:
    """What PPO learns on: the base env's observations as network features, those at the
    ``frame_stack`` lags stacked oldest first and flattened (what
    :class:`controllers.ppo.NumpyMlpPolicy` does by itself), behind the shield with config
    ``shield: "train"``."""
    from gymnasium.wrappers import FlattenObservation, FrameStackObservation

    env: gym.Env = make_base_env(config)
    if config["shield"] == "train":
        env = ShieldedActions(env)
    env = PolicyFeatures(env, config["features"])
    lags = frame_lags(config["frame_stack"])
    if len(lags) > 1:
        env = FrameStackObservation(env, lags[-1] + 1)
        if lags != tuple(range(len(lags))):
            env = LaggedFrames(env, lags)
        env = FlattenObservation(env)
    return env


class LaggedFrames(gym.ObservationWrapper):
    """Of a ``FrameStackObservation`` as deep as the oldest lag, the frames at the lags,
    oldest first: eight frames can then reach 6.4 s back."""

    def __init__(self, env: gym.Env, lags: tuple[int, ...]) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box) and space.shape[0] == lags[-1] + 1
        self.rows = history_rows(lags)
        self.observation_space = gym.spaces.Box(
            space.low[self.rows], space.high[self.rows], dtype=np.float32
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation)[self.rows]


# -- episodes with the scripted controller as expert -----------------------------------------
@dataclass
class EpisodeJob:
    """One episode to run: who drives, and how the executed actions are disturbed."""

    seed: int
    student: Any = None  # a NumpyMlpPolicy that drives, or None: the expert drives
    expert_share: float = 0.0  # per step, the expert's action is executed instead
    action_noise: float = 0.0  # std of the noise added to the executed action during a burst
    perturb_per_step: float = 0.0  # probability that a burst starts


def run_episode(env: gym.Env, expert: Any, job: EpisodeJob) -> dict[str, Any]:
    """Run one episode; the expert labels every observation, whoever drives.

    Returns the raw observations ``(T, 65)``, the expert's actions ``(T, 2)``, the rewards
    ``(T,)`` and the episode's outcome.
    """
    started = time.process_time()
    rng = np.random.default_rng([job.seed, 7])  # the episode's own disturbances
    obs, _ = env.reset(seed=job.seed)
    start = np.ones(1, dtype=bool)
    expert_state = student_state = None
    observations, labels, rewards = [], [], []
    info: dict[str, Any]
    perturb, done, info = 0, False, {}
    while not done:
        label, expert_state = expert.predict(obs, expert_state, start, True)
        executed = label
        if job.student is not None:
            own, student_state = job.student.predict(obs, student_state, start, True)
            if job.expert_share <= 0.0 or rng.random() >= job.expert_share:
                executed = own
        if perturb == 0 and job.perturb_per_step > 0 and rng.random() < job.perturb_per_step:
            perturb = int(rng.integers(PERTURB_STEPS[0], PERTURB_STEPS[1] + 1))
        if perturb > 0:
            perturb -= 1
            executed = executed + job.action_noise * rng.standard_normal(2)
        observations.append(obs)
        labels.append(label)
        obs, reward, terminated, truncated, info = env.step(
            np.clip(executed, -1.0, 1.0).astype(np.float32)
        )
        rewards.append(reward)
        start = np.zeros(1, dtype=bool)
        done = terminated or truncated
    return {
        "seed": job.seed,
        "observations": np.asarray(observations, np.float32),
        "actions": np.asarray(labels, np.float32),
        "rewards": np.asarray(rewards, np.float32),
        "success": bool(info["success"]),
        "collision": bool(info["collision"]),
        "ospace_intrusion": bool(info["ospace_intrusion_steps"] > 0),
        "final_position_error": float(info["final_position_error"]),
        "heading_error_deg": float(info["heading_error_deg"]),
        "cpu_s": time.process_time() - started,
    }


class Teacher:
    """The scripted controller as DAgger's expert, its last centimetres made learnable.

    The controller drives onto its spot to within 5 cm; so close, the bearing to the spot
    swings with every centimetre of perception's estimate and its turn commands flip from
    full left to full right, which no network can follow. Within ``arrive_radius`` of the
    spot (well inside the 0.25 m that counts as joined) the teacher therefore only turns to
    face the o-space centre, as the controller itself does once it has arrived, and then
    stands still. Everywhere else its actions are the controller's own; with ``detours``
    false, those of a controller that never turns back to go round the other way after being
    stuck (config ``teacher.detours``).
    """

    def __init__(
        self,
        arrive_radius: float,
        max_speed: float = 0.6,
        max_turn_rate: float = 1.2,
        detours: bool = True,
    ) -> None:
        from controllers.scripted import ScriptedJoinController

        # The env's speed limits: the controller's commands are fractions of them.
        self.controller = ScriptedJoinController(
            max_speed=max_speed, max_turn_rate=max_turn_rate, detours=detours
        )
        self.arrive_radius = float(arrive_radius)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        from controllers.scripted import ALIGNED

        action, state = self.controller.predict(observation, state, episode_start, deterministic)
        obs = np.asarray(observation, dtype=np.float64)
        if obs[O.SPOT_KNOWN] > 0.5 and math.hypot(obs[0], obs[1]) < self.arrive_radius:
            heading = math.atan2(obs[3], obs[2])
            c = self.controller
            turn = max(-1.0, min(1.0, c.turn_gain * heading / c.max_turn_rate))
            action = np.array([0.0, turn if abs(heading) >= ALIGNED else 0.0], np.float32)
        return action, state


_WORKER: dict[str, Any] = {}  # the env and expert of this process (a pool worker or the main)


def _init_worker(config: dict[str, Any]) -> None:
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)  # one core per worker: OpenCV's threads only slow small frames down
    _WORKER["threads"] = threadpool_limits(1)
    _WORKER["env"] = make_base_env(config)
    robot = robot_limits(config)
    teacher = config["teacher"]
    _WORKER["expert"] = Teacher(
        teacher["arrive_radius"],
        robot["max_speed"],
        robot["max_turn_rate"],
        detours=bool(teacher["detours"]),
    )


def _work(job: EpisodeJob) -> dict[str, Any]:
    return run_episode(_WORKER["env"], _WORKER["expert"], job)


class EpisodeRunner:
    """Runs :class:`EpisodeJob` s in ``workers`` processes (each builds its env once), or in
    this process with one worker. Results come back in the jobs' order, so a run is the same
    whatever the number of workers."""

    def __init__(self, config: dict[str, Any], workers: int) -> None:
        self.pool = None
        if workers > 1:
            # spawn: the workers start clean, whatever threads torch has in this process.
            context = multiprocessing.get_context("spawn")
            self.pool = context.Pool(workers, _init_worker, (config,))
        else:
            _init_worker(config)

    def run(
        self, jobs: list[EpisodeJob], desc: str, show_progress: bool = True
    ) -> list[dict[str, Any]]:
        from tqdm import tqdm

        results: Iterable[dict[str, Any]] = (
            self.pool.imap(_work, jobs) if self.pool is not None else map(_work, jobs)
        )
        return list(
            tqdm(results, total=len(jobs), desc=desc, file=sys.stderr, disable=not show_progress)
        )

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool.join()
            self.pool = None
        else:
            env = _WORKER.pop("env", None)
            if env is not None:
                env.close()


def outcome(episodes: list[dict[str, Any]]) -> dict[str, float]:
    """Success, collision and o-space intrusion rates and median errors of episodes."""
    n = max(1, len(episodes))
    success = [e for e in episodes if e["success"]]
    report = {
        "episodes": len(episodes),
        "success_rate": sum(e["success"] for e in episodes) / n,
        "collision_rate": sum(e["collision"] for e in episodes) / n,
        "ospace_intrusion_rate": sum(e["ospace_intrusion"] for e in episodes) / n,
        "mean_return": float(np.mean([e["rewards"].sum() for e in episodes])) if episodes else 0,
    }
    for key in ("final_position_error", "heading_error_deg"):
        values = [e[key] for e in success if math.isfinite(e[key])]
        # None, not NaN, when nothing succeeded: the report must stay valid JSON.
        report[f"{key}_median_success"] = float(np.median(values)) if values else None
    report["worker_cpu_s"] = float(sum(e["cpu_s"] for e in episodes))
    return report


# -- the demonstrations ----------------------------------------------------------------------
def _mirror_signs() -> np.ndarray:
    """Per-slot factors of the observation seen in a mirror (the robot's y axis flipped)."""
    sign = np.ones(O.SIZE, dtype=np.float32)
    people = np.arange(O.PEOPLE.start, O.PEOPLE.stop).reshape(O.N_PEOPLE, O.PERSON_FIELDS)
    obstacles = np.arange(O.OBSTACLES.start, O.OBSTACLES.stop).reshape(
        O.N_OBSTACLES, O.OBSTACLE_FIELDS
    )
    lateral = [O.SPOT.start + 1, O.SPOT_HEADING.start + 1, O.CENTER.start + 1]
    lateral += [O.VELOCITY.start + 1, *people[:, 1], *people[:, 3], *obstacles[:, 1]]
    sign[lateral] = -1.0  # y, sin of a relative yaw, turn rate
    return sign


def mirror_observations(observations: np.ndarray) -> np.ndarray:
    """Observations ``(..., 65)`` of the mirror-image world (left and right swapped).

    Every lateral quantity changes sign. The viewing angle does so only for face-to-face
    pairs: the other formations fold it by ``abs`` (:func:`fjoin_env.formations.
    viewing_angle`), so a mirror leaves it alone; a face-to-face bin of +90 is filed as -90.
    """
    from fjoin_env.formations import ALL_FORMATIONS

    obs = np.asarray(observations)
    mirrored = obs * _mirror_signs()
    face_to_face = obs[..., O.FORMATION.start + ALL_FORMATIONS.index("face-to-face")] > 0.5
    bins = obs[..., O.VIEW_BIN]  # -90, -60, ..., 90 deg: reversed, they mirror
    flipped = bins[..., ::-1].copy()
    flipped[..., 0] += flipped[..., -1]  # the +90 view of a pair is its -90 view
    flipped[..., -1] = 0.0
    mirrored[..., O.VIEW_BIN] = np.where(face_to_face[..., None], flipped, bins)
    angle = obs[..., O.VIEW_ANGLE]
    mirrored[..., O.VIEW_ANGLE] = np.where(face_to_face, -angle, angle)
    return mirrored.astype(obs.dtype, copy=False)


def mirror_actions(actions: np.ndarray) -> np.ndarray:
    """Actions ``(..., 2)`` in the mirror-image world: the same speed, the opposite turn."""
    return np.asarray(actions) * np.array([1.0, -1.0], dtype=np.float32)


class Demonstrations:
    """Episodes of (observation, expert action, discounted return), to fit on with the
    ``frame_stack`` latest observations of every step."""

    def __init__(self, gamma: float, mirror: bool = False) -> None:
        self.gamma = gamma
        self.mirror = mirror  # also keep every episode's mirror image (see fit.mirror)
        self.observations: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.returns: list[np.ndarray] = []
        self.handedness: list[float] = []  # per episode: 1 as driven, -1 its mirror image

    def add(self, episodes: list[dict[str, Any]]) -> None:
        for e in episodes:
            g, out = 0.0, np.empty(len(e["rewards"]), np.float32)
            for t in range(len(out) - 1, -1, -1):
                g = float(e["rewards"][t]) + self.gamma * g
                out[t] = g
            self.observations.append(e["observations"])
            self.actions.append(e["actions"])
            self.returns.append(out)
            self.handedness.append(1.0)
            if self.mirror:
                self.observations.append(mirror_observations(e["observations"]))
                self.actions.append(mirror_actions(e["actions"]))
                self.returns.append(out)
                self.handedness.append(-1.0)

    def __len__(self) -> int:
        return sum(len(a) for a in self.actions)

    def arrays(self, frame_stack: int | list[int]) -> dict[str, np.ndarray]:
        """Concatenated arrays and ``history`` ``(N, frames)``: the rows of the observations
        each step stacks (at the lags of :func:`controllers.ppo.frame_lags`), oldest first,
        padded with its episode's first row."""
        lengths = [len(a) for a in self.actions]
        starts = np.repeat(np.cumsum([0, *lengths[:-1]]), lengths)
        rows = np.arange(len(starts))
        lags = np.array(frame_lags(frame_stack)[::-1])
        history = np.maximum(rows[:, None] - lags[None, :], starts[:, None])
        return {
            "observations": np.concatenate(self.observations),
            "actions": np.concatenate(self.actions),
            "returns": np.concatenate(self.returns),
            "handedness": np.repeat(np.array(self.handedness, np.float32), lengths),
            "history": history,
        }


def _network_inputs(data: Demonstrations, config: dict[str, Any]) -> tuple[dict, Any, Any]:
    """The demonstrations' arrays, their frames as network features ``obs`` and the rows
    each step stacks (``history``): step ``i``'s input is ``obs[history[i]]`` flattened."""
    import torch

    from controllers.ppo import frame_features

    arrays = data.arrays(config["frame_stack"])
    obs = torch.as_tensor(
        frame_features(
            arrays["observations"], config["features"], handedness=arrays["handedness"]
        ).astype(np.float32)
    )
    return arrays, obs, torch.as_tensor(arrays["history"])


def _minibatches(
    obs: Any, history: Any, batch: int, epochs: int, rng: np.random.Generator
) -> Iterable[tuple[int, Any, Any]]:
    """``(epoch, step indices, network inputs)`` over ``epochs`` shuffled passes."""
    import torch

    n = len(history)
    for epoch in range(epochs):
        order = torch.as_tensor(rng.permutation(n))
        for start in range(0, n, batch):
            idx = order[start : start + batch]
            yield epoch, idx, obs[history[idx]].reshape(len(idx), -1)


def _last_epoch_mean(losses: list[tuple[int, float, int]], epochs: int, n: int) -> float:
    """Mean per-sample loss of the last pass (NaN without one): what the fit reports."""
    last = [loss * size for epoch, loss, size in losses if epoch == epochs - 1]
    return sum(last) / n if last else float("nan")


def fit_demonstrations(
    policy: Any,
    data: Demonstrations,
    config: dict[str, Any],
    rng: np.random.Generator,
    epochs: int,
) -> dict[str, float]:
    """Regress the actor's mean onto the expert's actions (``epochs`` passes): their mean
    (``fit.loss`` "mse") or their median ("l1")."""
    import torch

    fit = config["fit"]
    arrays, obs, history = _network_inputs(data, config)
    act = torch.as_tensor(arrays["actions"])
    params = [
        *policy.mlp_extractor.policy_net.parameters(),
        *policy.action_net.parameters(),
    ]
    optimiser = torch.optim.Adam(params, lr=float(fit["learning_rate"]))
    batch = int(fit["batch_size"])
    brake_weight = float(fit["brake_weight"])
    # Where the expert turns either way from what the network sees (its memory decided, or a
    # mirror image says the other), the mean of its turns is no turn at all: standing still.
    # The median is one of the ways the expert turns.
    median = fit["loss"] == "l1"
    n = len(act)
    steps = max(1, epochs * math.ceil(n / batch))
    # Cosine decay to a tenth: late steps polish rather than jump between minima.
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda s: 0.1 + 0.45 * (1.0 + math.cos(math.pi * min(1.0, s / steps)))
    )
    losses = []
    for epoch, idx, x in _minibatches(obs, history, batch, epochs, rng):
        latent_pi = policy.mlp_extractor.forward_actor(policy.pi_features_extractor(x))
        error = policy.action_net(latent_pi) - act[idx]
        # Driving on where the expert brakes is how imitations collide: forward commands
        # above the expert's cost 1 + brake_weight times as much as those below.
        weight = torch.ones_like(error)
        weight[:, 0] += brake_weight * (error[:, 0] > 0)
        loss = (weight * (error.abs() if median else error * error)).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        losses.append((epoch, float(loss.detach()), len(idx)))
    return {"samples": n, "actor_loss": _last_epoch_mean(losses, epochs, n)}


def fit_critic(
    policy: Any,
    data: Demonstrations,
    config: dict[str, Any],
    rng: np.random.Generator,
    epochs: int,
) -> dict[str, float]:
    """Regress the critic onto the demonstrations' discounted returns, so PPO starts with
    advantages that mean something instead of a random baseline."""
    import torch

    fit = config["fit"]
    arrays, obs, history = _network_inputs(data, config)
    ret = torch.as_tensor(arrays["returns"]).unsqueeze(1)
    params = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
    optimiser = torch.optim.Adam(params, lr=float(fit["learning_rate"]))
    n = len(ret)
    losses = []
    for epoch, idx, x in _minibatches(obs, history, int(fit["batch_size"]), epochs, rng):
        latent = policy.mlp_extractor.forward_critic(policy.vf_features_extractor(x))
        loss = torch.nn.functional.mse_loss(policy.value_net(latent), ret[idx])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append((epoch, float(loss.detach()), len(idx)))
    return {"samples": n, "critic_mse": _last_epoch_mean(losses, epochs, n)}


def make_policy(config: dict[str, Any]) -> Any:
    """A fresh SB3 ``ActorCriticPolicy`` (what ``PPO("MlpPolicy")`` builds) for the stacked,
    scaled observation."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    return ActorCriticPolicy(
        training_observation_space(config),
        gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
        lambda _: float(config["ppo"]["learning_rate"]),
        **policy_kwargs(config),
    )


def policy_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    import torch

    return {
        "net_arch": architecture(config),
        "activation_fn": {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[config["activation"]],
        "log_std_init": float(config["log_std_init"]),
    }


def architecture(config: dict[str, Any]) -> dict[str, list[int]]:
    """Hidden widths of the actor (``pi``) and the critic (``vf``): config ``net_arch`` is
    one list for both or, as in SB3, a dict of the two."""
    arch = config["net_arch"]
    if isinstance(arch, dict):
        if set(arch) != {"pi", "vf"}:
            raise ValueError(f"config net_arch as a dict takes keys pi and vf, got {sorted(arch)}")
        return {k: [int(w) for w in arch[k]] for k in ("pi", "vf")}
    return {"pi": [int(w) for w in arch], "vf": [int(w) for w in arch]}


def training_observation_space(config: dict[str, Any]) -> gym.spaces.Box:
    """The space of :func:`make_training_env`'s observations, without building the env."""
    from fjoin_env.config import default_config, merge_config

    k = len(frame_lags(config["frame_stack"]))
    env_config = merge_config(default_config(), config.get("env_config") or {})
    one = features_space(config["features"], float(env_config["observation"]["max_range"]))
    return gym.spaces.Box(np.tile(one.low, k), np.tile(one.high, k), dtype=np.float32)


# -- export ----------------------------------------------------------------------------------
def actor_weights(policy: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """The actor's Linear layers (hidden ones, then the action layer) as numpy arrays."""
    import torch

    layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    layers.append(policy.action_net)
    return [
        (m.weight.detach().cpu().numpy().copy(), m.bias.detach().cpu().numpy().copy())
        for m in layers
    ]


def numpy_policy(policy: Any, config: dict[str, Any]) -> Any:
    """The torch actor as the shipped numpy policy (same weights, same stacking), as training
    drives it: behind the shield only with config ``shield: "train"``."""
    from controllers.ppo import NumpyMlpPolicy, observation_scale

    return NumpyMlpPolicy(
        actor_weights(policy),
        policy.log_std.detach().cpu().numpy(),
        observation_scale(),
        activation=config["activation"],
        frame_stack=config["frame_stack"],
        features=config["features"],
        shield=config["shield"] == "train",
        max_speed=robot_limits(config)["max_speed"],
    )


def robot_limits(config: dict[str, Any]) -> dict[str, float]:
    """The training env's ``robot`` speed limits: ``max_speed`` [m/s] (what the shield reads
    a forward command of 1 as, recorded in the policy file) and ``max_turn_rate`` [rad/s]."""
    from fjoin_env.config import default_config, merge_config

    robot = merge_config(default_config(), config.get("env_config"))["robot"]
    return {"max_speed": float(robot["max_speed"]), "max_turn_rate": float(robot["max_turn_rate"])}


# -- training --------------------------------------------------------------------------------
class Trainer:
    """The three stages over one :class:`EpisodeRunner`, keeping the best policy seen."""

    def __init__(self, config: dict[str, Any], out: Path, show_progress: bool) -> None:
        self.config = config
        self.out = out
        self.show = show_progress
        self.seed = int(config["seed"])
        self.next_seed = self.seed  # training episodes take seeds from here on, one each
        self.rng = np.random.default_rng(self.seed)
        workers = int(config["n_envs"]) if config["vec_env"] == "subproc" else 1
        self.runner = EpisodeRunner(config, workers)
        validation = config["validation"]
        self.validation_seeds = [
            int(validation["seed"]) + k for k in range(int(validation["episodes"]))
        ]
        self.best: dict[str, Any] | None = None
        self.logger: Any = None
        self.data = Demonstrations(float(config["ppo"]["gamma"]), bool(config["fit"]["mirror"]))

    def seeds(self, n: int) -> list[int]:
        out = list(range(self.next_seed, self.next_seed + n))
        self.next_seed += n
        return out

    def validate(self, policy: Any, label: str) -> dict[str, Any]:
        """Score ``policy`` on the validation episodes; keep it if it is the best so far."""
        student = numpy_policy(policy, self.config)
        jobs = [EpisodeJob(s, student, expert_share=0.0) for s in self.validation_seeds]
        if not jobs:
            return {}
        report: dict[str, Any] = outcome(self.runner.run(jobs, f"validate {label}", self.show))
        report["stage"] = label
        # Joining matters most; among equals, fewer collisions.
        score = (report["success_rate"], -report["collision_rate"])
        if self.best is None or score > self.best["score"]:
            self.best = {
                "score": score,
                "stage": label,
                "report": report,
                "state_dict": copy.deepcopy(policy.state_dict()),
            }
        self._log({f"validation/{k}": v for k, v in report.items() if k != "stage"})
        print(f"validation {label}: {json.dumps(report)}", file=sys.stderr)
        return report

    def _log(self, values: dict[str, Any]) -> None:
        if self.logger is None:
            return
        for key, value in values.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                self.logger.record(key, value)
        self.logger.dump(step=self.next_seed - self.seed)

    def imitate(self, policy: Any) -> dict[str, Any]:
        """Stages 1 and 2: demonstrations, then DAgger rounds."""
        demos, dagger, fit = self.config["demos"], self.config["dagger"], self.config["fit"]
        data = self.data
        report: dict[str, Any] = {}
        t0 = time.perf_counter()
        jobs = [
            EpisodeJob(
                s,
                None,
                action_noise=float(demos["action_noise"]),
                perturb_per_step=float(demos["perturb_per_step"]),
            )
            for s in self.seeds(int(demos["episodes"]))
        ]
        if jobs:
            episodes = self.runner.run(jobs, "demonstrations", self.show)
            data.add(episodes)
            report["demonstrations"] = outcome(episodes)  # the expert, disturbed
            report["demonstrations"]["wall_time_s"] = time.perf_counter() - t0
            self._log({f"demos/{k}": v for k, v in report["demonstrations"].items()})
            t1 = time.perf_counter()
            report["fit"] = [fit_demonstrations(policy, data, self.config, self.rng, fit["epochs"])]
            report["fit"][-1]["wall_time_s"] = time.perf_counter() - t1
        rounds = int(dagger["rounds"])
        first, last = (float(v) for v in dagger["expert_share"])
        report["dagger"] = []
        for r in range(rounds):
            t1 = time.perf_counter()
            share = first if rounds == 1 else first + (last - first) * r / (rounds - 1)
            student = numpy_policy(policy, self.config)
            jobs = [
                EpisodeJob(s, student, expert_share=share)
                for s in self.seeds(int(dagger["episodes"]))
            ]
            episodes = self.runner.run(jobs, f"dagger {r + 1}/{rounds}", self.show)
            data.add(episodes)
            stats = outcome(episodes)
            stats.update(expert_share=share, rollout_wall_time_s=time.perf_counter() - t1)
            t2 = time.perf_counter()
            stats.update(fit_demonstrations(policy, data, self.config, self.rng, dagger["epochs"]))
            stats["fit_wall_time_s"] = time.perf_counter() - t2
            report["dagger"].append(stats)
            self._log({f"dagger/{k}": v for k, v in stats.items()})
            print(f"dagger round {r + 1}: {json.dumps(stats)}", file=sys.stderr)
        report["samples"] = len(data)
        report["wall_time_s"] = time.perf_counter() - t0
        return report

    def reinforce(self, policy: Any) -> dict[str, Any]:
        """Stage 3: PPO from the imitation, validated every ``validate_every`` steps."""
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import (
            BaseCallback,
            CallbackList,
            CheckpointCallback,
        )
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        config, trainer = self.config, self
        total = int(config["total_timesteps"])
        n_envs = int(config["n_envs"])
        t0 = time.perf_counter()
        classes: dict[str, type[DummyVecEnv] | type[SubprocVecEnv]]
        classes = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}
        vec_env = make_vec_env(
            make_training_env,
            n_envs=n_envs,
            seed=self.seed + 1_000_000,  # then each env's own stream: no evaluation seed
            vec_env_cls=classes[config["vec_env"]],
            vec_env_kwargs={"start_method": "spawn"} if config["vec_env"] == "subproc" else None,
            env_kwargs={"config": config},
        )
        model = PPO(
            "MlpPolicy",
            vec_env,
            seed=self.seed,
            device="cpu",
            verbose=0,
            policy_kwargs=policy_kwargs(config),
            **config["ppo"],
        )
        model.policy.load_state_dict(policy.state_dict())
        with torch.no_grad():
            model.policy.log_std.fill_(float(config["log_std_init"]))
        critic = {}
        if len(self.data):
            t1 = time.perf_counter()
            critic = fit_critic(
                model.policy, self.data, config, self.rng, int(config["fit"]["critic_epochs"])
            )
            critic["wall_time_s"] = time.perf_counter() - t1
        model.set_logger(self.logger)
        every = max(1, int(config["validate_every"]) // n_envs) if config["validate_every"] else 0

        class Progress(BaseCallback):
            """A tqdm bar of environment steps on stderr (SB3's own bar needs ``rich``), and
            a validation every ``validate_every`` steps."""

            def _on_training_start(self) -> None:
                from tqdm import tqdm

                self.bar = tqdm(
                    total=total, desc="ppo", unit="step", file=sys.stderr, disable=not trainer.show
                )

            def _on_step(self) -> bool:
                self.bar.update(self.training_env.num_envs)
                if every and self.n_calls % every == 0:
                    trainer.validate(self.model.policy, f"ppo {self.num_timesteps}")
                return True

            def _on_training_end(self) -> None:
                self.bar.close()

        callbacks = CallbackList(
            [
                Progress(),
                CheckpointCallback(
                    save_freq=max(1, int(config["checkpoint_every"]) // n_envs),
                    save_path=str(self.out / "checkpoints"),
                    name_prefix="ppo",
                ),
            ]
        )
        model.learn(total_timesteps=total, callback=callbacks, progress_bar=False)
        vec_env.close()
        policy.load_state_dict(model.policy.state_dict())
        return {
            "timesteps": int(model.num_timesteps),
            "critic_fit": critic,
            "wall_time_s": time.perf_counter() - t0,
        }


def train(config: dict[str, Any], out: Path, show_progress: bool = True) -> dict[str, Any]:
    """Run the stages; write logs, checkpoints and the policy pair into ``out``."""
    import torch
    from stable_baselines3.common.logger import configure

    from controllers.ppo import observation_scale, save_policy
    from perception.wrapper import resolved_options

    check_config(config)
    started, cpu_started = time.perf_counter(), time.process_time()
    load_started = os.getloadavg()[0]
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    children_started = usage.ru_utime + usage.ru_stime
    torch.set_num_threads(1)
    torch.manual_seed(int(config["seed"]))
    out.mkdir(parents=True, exist_ok=True)
    policy = make_policy(config)
    trainer = Trainer(config, out, show_progress)
    trainer.logger = configure(str(out), ["csv", "tensorboard"])
    report: dict[str, Any] = {
        "seed": int(config["seed"]),
        "n_envs": int(config["n_envs"]),
        "observation": config["observation"],
        "frame_stack": config["frame_stack"],
        "features": config["features"],
        "shield": config["shield"],
        "net_arch": architecture(config),
    }
    try:
        report["imitation"] = trainer.imitate(policy)
        report["validation"] = [trainer.validate(policy, "imitation")]
        if int(config["total_timesteps"]) > 0:
            report["ppo"] = trainer.reinforce(policy)
            report["validation"].append(trainer.validate(policy, "ppo end"))
    finally:
        trainer.runner.close()
        trainer.logger.close()  # flushes and closes progress.csv and the TensorBoard events
    if trainer.best is not None:
        policy.load_state_dict(trainer.best["state_dict"])
        report["chosen"] = {"stage": trainer.best["stage"], **trainer.best["report"]}
    report["training_episode_seeds"] = [int(config["seed"]), trainer.next_seed - 1]
    report["wall_time_s"] = time.perf_counter() - started
    # CPU time says what the wall time would be on a quiet machine: the machine is shared.
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    report["cpu_time_s"] = {
        "main": time.process_time() - cpu_started,
        "workers": children.ru_utime + children.ru_stime - children_started,
    }
    report["load_average"] = [load_started, os.getloadavg()[0]]
    report["torch_threads"] = torch.get_num_threads()
    training = dict(report)
    training["config"] = {k: v for k, v in config.items() if k != "_doc"}
    header, arrays = save_policy(
        out / "ppo_join.json",
        actor_weights(policy),
        policy.log_std.detach().cpu().numpy(),
        observation_scale(),
        config["activation"],
        training,
        frame_stack=config["frame_stack"],
        features=config["features"],
        shield=config["shield"] != "off",
        max_speed=robot_limits(config)["max_speed"],
        # An oracle-trained policy never saw perception; one trained on it records all the
        # options, not only those the config set.
        perception=resolved_options(config["perception"])
        if config["observation"] == "perception"
        else {},
    )
    report["policy"] = {
        "header": str(header),
        "arrays": str(arrays),
        "bytes": header.stat().st_size + arrays.stat().st_size,
    }
    report["logs"] = str(out)
    return report


# -- command line ----------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help=f"JSON file of hyperparameters merged over the defaults ({DEFAULT_CONFIG.name})",
    )
    parser.add_argument(
        "--timesteps", type=int, default=None, help="PPO steps (config: total_timesteps)"
    )
    parser.add_argument("--seed", type=int, default=None, help="seed (config: seed)")
    parser.add_argument(
        "--n-envs", type=int, default=None, help="parallel envs and workers (config: n_envs)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("fjoin_ppo"),
        help="folder for logs, checkpoints and ppo_join.{json,npz} (default fjoin_ppo)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if args.timesteps is not None:
        if args.timesteps < 0:
            raise SystemExit("--timesteps must be at least 0")
        config["total_timesteps"] = args.timesteps
    if args.seed is not None:
        config["seed"] = args.seed
    if args.n_envs is not None:
        if args.n_envs < 1:
            raise SystemExit("--n-envs must be at least 1")
        config["n_envs"] = args.n_envs
    report = train(config, args.out, show_progress=True)
    if args.json:
        print(json.dumps(report))
    else:
        print(json.dumps(report, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fjoin train ppo", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
