"""The shipped PPO joining policy, run in plain numpy: no torch, no SB3, no pickle.

``fjoin train ppo`` trains a stable-baselines3 ``MlpPolicy`` and exports its *actor* (the
layers that give the action mean, and the log standard deviation) as a policy file pair:

* ``NAME.json``, the header: ``format`` (``"fjoin-ppo-mlp"``), ``version`` (6; versions 1
  to 5 still load: version 1 sees one raw frame), ``obs_size`` (65, the layout of
  :mod:`fjoin_env.observation`), ``frame_stack`` (how many observations the network sees,
  oldest first), ``frame_lags`` (from version 4: how many steps back each of them is,
  ascending from 0; before, the ``frame_stack`` latest), ``features`` (what the network
  makes of one observation, see :func:`frame_features`), ``net_arch`` (hidden layer widths),
  ``activation`` (``"tanh"`` or ``"relu"``), ``shield`` (optional, default false: the
  network runs behind the clearance shield of :mod:`controllers.safety`), ``action``
  (``low``/``high`` the mean is clipped to; the env scales [-1, 1] to speeds itself;
  ``max_speed``, optional, default 0.6, the training env's ``robot.max_speed`` [m/s]: the
  speed the shield takes a forward command of 1 to mean), ``perception`` (the keyword
  arguments of :class:`perception.wrapper.PerceptionObservation` the policy was trained
  behind, so that it is evaluated behind the same; versions 1 and 2 predate the key and were
  trained behind :data:`LEGACY_PERCEPTION`, versions up to 4 behind
  :data:`BEFORE_VERSION_5`, up to 5 behind :data:`BEFORE_VERSION_6`, up to 6 behind
  :data:`BEFORE_VERSION_7`), ``weights_sha256``
  (of the ``.npz``) and ``training`` (the configuration, wall and CPU time, the measured
  figures).
* ``NAME.npz``, the arrays, loaded with ``allow_pickle=False``: ``obs_scale`` (65 factors one
  raw observation is multiplied by, the same the training applied), ``w0, b0, w1, b1, ...``
  (``w`` of shape ``(out, in)`` as in ``torch.nn.Linear``; the last pair is the action
  layer) and ``log_std`` (2).

:func:`load_policy` checks the header, the checksum and every shape before it returns a
:class:`NumpyMlpPolicy`, which has the ``predict`` signature all controllers share. A policy
that sees several frames keeps them itself, in the ``state`` its ``predict`` returns (as a
recurrent SB3 policy does), so callers such as ``fjoin evaluate`` need no frame-stacking
wrapper: :func:`stack_frames` is the stacking of gymnasium's ``FrameStackObservation``
(padding ``"reset"``) followed by ``FlattenObservation``, which training uses (with frames
spaced out, training picks the lagged frames from a stack as deep as the oldest).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from controllers.safety import MAX_SPEED, shield_actions
from fjoin_env import observation as O
from perception.options import check_options, option_number

FORMAT = "fjoin-ppo-mlp"
VERSION = 7
# version 1: one raw frame, no "frame_stack" or "features" keys; 1 and 2: no "perception";
# 1 to 3: no "frame_lags" (the frame_stack latest observations); 1 to 4: perception had no
# "walker_forget_s" (walkers kept like anyone else); 1 to 5: no "settled_blend" (estimates
# frozen on the spot) nor "target_hold_s" (a target group the detector loses is lost); 1 to 6:
# no "side_by_side_within_deg" (pairs side by side within recognise's 45 deg)
READABLE_VERSIONS = (1, 2, 3, 4, 5, 6, 7)
# [steps] a bound on how far back a network looks: the registered episodes last 600 steps,
# and every frame stacked before an episode's start is its first observation.
MAX_FRAME_LAG = 1000
# The wrapper option in which the perception policy files of versions 1 and 2 were trained
# behind differs from today's defaults: members of the target group forgotten after 30 s out
# of view. (Perception has changed in other ways since, which no option brings back.)
LEGACY_PERCEPTION: dict[str, float | None] = {"member_out_of_view_s": 30.0}
# Options perception gained after version 4, as files up to then were trained: without them.
BEFORE_VERSION_5: dict[str, float | None] = {"walker_forget_s": None}
BEFORE_VERSION_6: dict[str, float | None] = {"settled_blend": 0.0, "target_hold_s": 0.0}
BEFORE_VERSION_7: dict[str, float | None] = {"side_by_side_within_deg": 45.0}
ACTIVATIONS = ("tanh", "relu")
FEATURES = ("raw", "polar", "polar_handed")
ACTION_SIZE = 2
POLICY_DIR = Path(__file__).resolve().parent / "policies"
DEFAULT_POLICY = POLICY_DIR / "ppo_join.json"
POSITION_SCALE = 0.25  # [1/m] positions enter the network in units of 4 m, so tanh units work
N_POINTS = 2 + O.N_PEOPLE + O.N_OBSTACLES  # spot, centre, people, obstacle points


class PolicyFileError(ValueError):
    """A policy file is missing, corrupt or does not fit the observation."""


def observation_scale() -> np.ndarray:
    """Per-slot factors that bring the 65-float observation to order one.

    Positions (spot, centre, radius, people, obstacle points) are in metres up to
    ``max_range`` (12 m): they are scaled by :data:`POSITION_SCALE`. Every other slot
    (cos/sin, one-hots, flags, confidence, speeds) is already of order one.
    """
    scale = np.ones(O.SIZE, dtype=np.float32)
    scale[O.SPOT] = POSITION_SCALE
    scale[O.CENTER] = POSITION_SCALE
    scale[O.RADIUS] = POSITION_SCALE
    scale[_person_slots()[:, :2]] = POSITION_SCALE
    scale[_obstacle_slots()[:, :2]] = POSITION_SCALE
    return scale


def _person_slots() -> np.ndarray:
    return np.arange(O.PEOPLE.start, O.PEOPLE.stop).reshape(O.N_PEOPLE, O.PERSON_FIELDS)


def _obstacle_slots() -> np.ndarray:
    return np.arange(O.OBSTACLES.start, O.OBSTACLES.stop).reshape(O.N_OBSTACLES, O.OBSTACLE_FIELDS)


def frame_size(features: str) -> int:
    """Network inputs per observation: 65 (``"raw"``), 95 (``"polar"``) or 96
    (``"polar_handed"``)."""
    _check_features(features)
    polar = 3 * N_POINTS if features.startswith("polar") else 0
    return O.SIZE + polar + (features == "polar_handed")


def frame_features(
    observations: np.ndarray,
    features: str,
    obs_scale: np.ndarray | None = None,
    handedness: float | np.ndarray = 1.0,
) -> np.ndarray:
    """What the network sees of raw observations ``(..., 65)``: ``(..., frame_size)``.

    ``"raw"``: the observation times ``obs_scale`` (:func:`observation_scale` by default).
    ``"polar"``: the same, then for the spot, the o-space centre, the 5 people and the 3
    obstacle points their distance (times :data:`POSITION_SCALE`) and the cos and sin of
    their bearing from the robot, zero where absent. The controller being imitated steers by
    bearings and distances; handing them to the network spares it learning ``atan2``.
    ``"polar_handed"``: the same, then ``handedness`` (a scalar, or one per observation):
    1 for the world as it is, -1 for its mirror image, which only the imitation's mirrored
    demonstrations are (``fjoin train ppo``, ``fit.mirror``). Where the world is its own
    mirror image (nothing in view; someone straight ahead of the spot) the expert still
    picks a way to turn, and the mirrored data the other: without this input the network
    learns their mean, no turn at all, and stands still.
    """
    _check_features(features)
    obs = np.asarray(observations, dtype=np.float64)
    scale = observation_scale() if obs_scale is None else obs_scale
    scaled = obs * scale
    if features == "raw":
        return scaled
    slots = np.concatenate(
        [
            np.array([[0, 1], [4, 5]]),
            _person_slots()[:, :2],
            _obstacle_slots()[:, :2],
        ]
    )
    present = np.concatenate(
        [
            obs[..., [O.SPOT_KNOWN, O.SPOT_KNOWN]],
            obs[..., _person_slots()[:, 5]],
            obs[..., _obstacle_slots()[:, 2]],
        ],
        axis=-1,
    )
    x, y = obs[..., slots[:, 0]], obs[..., slots[:, 1]]
    distance = np.hypot(x, y)
    safe = np.maximum(distance, 1e-6)
    on = (present > 0.5) & (distance > 1e-6)
    polar = np.stack(
        [distance * POSITION_SCALE * on, x / safe * on, y / safe * on], axis=-1
    ).reshape(*obs.shape[:-1], 3 * N_POINTS)
    if features == "polar":
        return np.concatenate([scaled, polar], axis=-1)
    hand = np.broadcast_to(np.asarray(handedness, dtype=np.float64), obs.shape[:-1])
    return np.concatenate([scaled, polar, hand[..., None]], axis=-1)


def frame_lags(frame_stack: Any) -> tuple[int, ...]:
    """How many steps back each frame a network sees is, ascending from 0 (now).

    ``frame_stack`` is a number ``k`` (the ``k`` latest observations: lags ``0 .. k-1``) or
    the lags themselves, such as ``[0, 1, 2, 4, 8, 16, 32, 64]``: eight frames that reach
    6.4 s back, long enough to show which way round the robot has been going or that it has
    been stuck, which the last eight steps (0.8 s) do not. The network sees them oldest
    first. Raises :class:`PolicyFileError` for anything else.
    """
    if isinstance(frame_stack, int) and not isinstance(frame_stack, bool):
        if frame_stack < 1:
            raise PolicyFileError(f"frame_stack must be a positive integer, got {frame_stack!r}")
        return tuple(range(frame_stack))
    if not isinstance(frame_stack, (list, tuple)) or not all(
        isinstance(lag, int) and not isinstance(lag, bool) for lag in frame_stack
    ):
        raise PolicyFileError(
            f"frame_stack must be a positive integer or a list of lags [steps], got {frame_stack!r}"
        )
    lags = tuple(frame_stack)
    if not lags or lags[0] != 0 or any(b <= a for a, b in zip(lags, lags[1:])):
        raise PolicyFileError(
            f"frame lags must rise from 0 (the observation now), each further back than the "
            f"last, got {list(lags)}"
        )
    if lags[-1] > MAX_FRAME_LAG:
        raise PolicyFileError(
            f"frame lag {lags[-1]} reaches further back than {MAX_FRAME_LAG} steps"
        )
    return lags


def history_rows(lags: tuple[int, ...]) -> np.ndarray:
    """Where the frames at ``lags`` (:func:`frame_lags`) lie, oldest first, in a history of
    the ``lags[-1] + 1`` latest observations, oldest first."""
    return lags[-1] - np.array(lags[::-1])


def stack_frames(
    history: np.ndarray | None,
    observation: np.ndarray,
    episode_start: np.ndarray | None,
    frame_stack: int,
) -> np.ndarray:
    """The latest ``frame_stack`` observations, oldest first: ``(n, frame_stack, size)``.

    ``history`` is the previous call's result (``None`` to start), ``observation`` a batch
    ``(n, size)``. A new episode (``episode_start`` true, or no history yet) fills every frame
    with its first observation, as ``FrameStackObservation(padding_type="reset")`` does.
    Returns a new array; ``history`` is left as it was.
    """
    obs = np.asarray(observation, dtype=np.float64)
    fresh = np.repeat(obs[:, None, :], frame_stack, axis=1)
    if history is None or history.shape != fresh.shape:
        return fresh
    stacked = np.concatenate([history[:, 1:], obs[:, None, :]], axis=1)
    if episode_start is not None:
        start = np.asarray(episode_start, dtype=bool).reshape(-1)
        if start.shape != (len(obs),):
            raise ValueError(f"episode_start has {start.size} flags for {len(obs)} observations")
        stacked[start] = fresh[start]
    return stacked


class NumpyMlpPolicy:
    """A PPO actor (MLP -> action mean) evaluated with numpy; SB3's ``predict`` signature.

    ``deterministic=True`` returns the clipped mean (what SB3's ``predict`` does); otherwise
    it samples the Gaussian with the trained ``log_std`` from ``rng``. ``frame_stack`` is a
    number of latest observations or a list of lags (:func:`frame_lags`). With one frame
    the policy keeps no memory and ``state`` is returned as it came; with more, ``state``
    is the ``(n, depth, 65)`` history of :func:`stack_frames`, ``depth`` the oldest lag
    plus one: pass back what ``predict`` returned, and ``episode_start`` (or
    ``state=None``) at a new episode. With ``shield`` the action passes
    :func:`controllers.safety.shield_actions` last (a forward command that would run into
    someone seen becomes zero), which reads a forward command of 1 as ``max_speed`` [m/s]:
    the ``robot.max_speed`` of the env the policy drives.
    ``perception`` holds the keyword arguments of
    :class:`perception.wrapper.PerceptionObservation` it was trained behind: run it on
    perception built with them (``fjoin evaluate`` does).
    """

    def __init__(
        self,
        weights: list[tuple[np.ndarray, np.ndarray]],
        log_std: np.ndarray,
        obs_scale: np.ndarray,
        activation: str = "tanh",
        action_low: float = -1.0,
        action_high: float = 1.0,
        header: dict[str, Any] | None = None,
        rng: np.random.Generator | None = None,
        frame_stack: int | list[int] | tuple[int, ...] = 1,
        features: str = "raw",
        shield: bool = False,
        max_speed: float = MAX_SPEED,
        perception: dict[str, float | None] | None = None,
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose one of {ACTIVATIONS}")
        self.frame_lags = frame_lags(frame_stack)
        _check_features(features)
        self.frame_stack = len(self.frame_lags)  # frames the network sees
        self.history_depth = self.frame_lags[-1] + 1  # observations kept to pick them from
        self._frame_rows = history_rows(self.frame_lags)
        self.features = features
        self.shield = bool(shield)
        self.max_speed = _check_max_speed(max_speed)
        self.perception = _check_perception(perception or {})
        self.weights = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in weights]
        self.log_std = np.asarray(log_std, np.float64)
        self.obs_scale = np.asarray(obs_scale, np.float64)
        self.activation = activation
        self.action_low = float(action_low)
        self.action_high = float(action_high)
        self.header = header or {}
        self.rng = rng if rng is not None else np.random.default_rng(0)
        _check_shapes(self.weights, self.log_std, self.obs_scale, self.frame_stack, features)

    @property
    def obs_size(self) -> int:
        """Values in one observation (65)."""
        return O.SIZE

    def network_inputs(self, history: np.ndarray) -> np.ndarray:
        """The first layer's inputs ``(n, frame_stack * frame_size)`` for the raw history
        ``(n, history_depth, 65)`` of :func:`stack_frames`, oldest first: the frames at the
        policy's lags."""
        frames = history[:, self._frame_rows]
        return frame_features(frames, self.features, self.obs_scale).reshape(len(history), -1)

    def action_mean(self, inputs: np.ndarray) -> np.ndarray:
        """The unclipped action mean for a batch of :meth:`network_inputs`."""
        h = inputs
        for w, b in self.weights[:-1]:
            h = h @ w.T + b
            h = np.tanh(h) if self.activation == "tanh" else np.maximum(h, 0.0)
        w, b = self.weights[-1]
        return h @ w.T + b

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_size:
            raise ValueError(
                f"expected an observation of shape ({self.obs_size},) or (n, {self.obs_size}), "
                f"got {obs.shape}"
            )
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation contains NaN or infinite values")
        batch = obs.reshape(-1, self.obs_size)
        if self.history_depth == 1:
            history = batch[:, None, :]
        else:
            previous = state if isinstance(state, np.ndarray) else None
            state = history = stack_frames(previous, batch, episode_start, self.history_depth)
        action = self.action_mean(self.network_inputs(history))
        if not deterministic:
            action = action + np.exp(self.log_std) * self.rng.standard_normal(action.shape)
        action = np.clip(action, self.action_low, self.action_high).astype(np.float32)
        if self.shield:
            action = shield_actions(batch, action, self.max_speed)
        return (action[0] if obs.ndim == 1 else action), state


def _check_max_speed(max_speed: Any) -> float:
    if isinstance(max_speed, bool) or not isinstance(max_speed, (int, float)):
        raise PolicyFileError(f"max_speed must be a number [m/s], got {max_speed!r}")
    if not (np.isfinite(max_speed) and max_speed > 0.0):
        raise PolicyFileError(f"max_speed must be a positive speed [m/s], got {max_speed!r}")
    return float(max_speed)


def _check_perception(perception: Any) -> dict[str, float | None]:
    # Shape and values: the names are checked by check_options where the wrapper is built.
    if not isinstance(perception, dict) or not all(isinstance(k, str) for k in perception):
        raise PolicyFileError(f"perception must be an object of options, got {perception!r}")
    try:
        return {k: None if v is None else option_number(k, v) for k, v in perception.items()}
    except ValueError as err:
        raise PolicyFileError(str(err)) from None


def _check_features(features: Any) -> None:
    if features not in FEATURES:
        raise PolicyFileError(f"unknown features {features!r}; known: {', '.join(FEATURES)}")


def _check_shapes(
    weights: list[tuple[np.ndarray, np.ndarray]],
    log_std: np.ndarray,
    obs_scale: np.ndarray,
    frame_stack: int = 1,
    features: str = "raw",
) -> None:
    if not weights:
        raise PolicyFileError("policy has no layers")
    if obs_scale.shape != (O.SIZE,):
        raise PolicyFileError(
            f"policy scales observations of {obs_scale.shape} values, the env gives {O.SIZE}"
        )
    width = frame_stack * frame_size(features)
    for k, (w, b) in enumerate(weights):
        if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
            raise PolicyFileError(
                f"layer {k}: weight {w.shape} and bias {b.shape} do not follow an input of "
                f"{width} values ({frame_stack} frame(s) of {features!r} features)"
            )
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise PolicyFileError(f"layer {k} has NaN or infinite weights")
        width = w.shape[0]
    if width != ACTION_SIZE or log_std.shape != (ACTION_SIZE,):
        raise PolicyFileError(
            f"policy outputs {width} actions (log_std {log_std.shape}), the env takes {ACTION_SIZE}"
        )


def _pair(path: Path) -> tuple[Path, Path]:
    """(header, arrays) paths from either file of the pair."""
    if path.suffix not in (".json", ".npz"):
        raise PolicyFileError(f"policy file must be NAME.json or NAME.npz, got {path}")
    return path.with_suffix(".json"), path.with_suffix(".npz")


def load_policy(
    path: str | Path | None = None,
    rng: np.random.Generator | None = None,
    shield: bool | None = None,
    max_speed: float | None = None,
) -> NumpyMlpPolicy:
    """Load a policy pair (``NAME.json`` + ``NAME.npz``; either path will do).

    ``None`` loads the shipped policy, :data:`DEFAULT_POLICY`. ``shield`` overrides the
    header's ``"shield"`` (whether the policy runs behind the clearance shield of
    :mod:`controllers.safety`; absent means no): ``False`` runs the bare network.
    ``max_speed`` [m/s] overrides the header's ``action.max_speed``: give the
    ``robot.max_speed`` of an env configured otherwise than the policy was trained on, so
    that the shield looks as far ahead as the robot drives. Raises
    :class:`PolicyFileError` naming the problem for a missing or corrupt file, a checksum
    mismatch, an unknown format or version, or a network that does not take the env's
    65-float observation.
    """
    given = Path(path) if path is not None else DEFAULT_POLICY
    header_path, arrays_path = _pair(given)
    missing_files = [p for p in (header_path, arrays_path) if not p.is_file()]
    if len(missing_files) == 2 or given in missing_files:
        raise PolicyFileError(f"policy file not found: {given}")
    if missing_files:
        raise PolicyFileError(
            f"policy {given} lacks its other half {missing_files[0]} (a policy is NAME.json "
            "with NAME.npz beside it)"
        )
    try:
        header = json.loads(header_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise PolicyFileError(f"policy header {header_path} is not valid JSON: {err}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise PolicyFileError(f"{header_path} is not a {FORMAT!r} policy header")
    if header.get("version") not in READABLE_VERSIONS:
        raise PolicyFileError(
            f"{header_path} has policy format version {header.get('version')!r}; this fjoin "
            f"reads versions {', '.join(map(str, READABLE_VERSIONS))}"
        )
    if header.get("obs_size") != O.SIZE:
        raise PolicyFileError(
            f"{header_path}: policy expects observations of {header.get('obs_size')} values, "
            f"the env gives {O.SIZE}"
        )
    frame_stack, features = header.get("frame_stack", 1), header.get("features", "raw")
    trained_shield = header.get("shield", False)
    if not isinstance(trained_shield, bool):
        raise PolicyFileError(
            f"{header_path}: shield must be true or false, got {trained_shield!r}"
        )
    action = header.get("action", {})
    if not isinstance(action, dict):
        raise PolicyFileError(f"{header_path}: action must be an object, got {action!r}")
    try:
        if isinstance(frame_stack, bool) or not isinstance(frame_stack, int) or frame_stack < 1:
            raise PolicyFileError(f"frame_stack must be a positive integer, got {frame_stack!r}")
        lags = frame_lags(header.get("frame_lags", frame_stack))
        if len(lags) != frame_stack:
            raise PolicyFileError(
                f"frame_lags lists {len(lags)} lags for a frame_stack of {frame_stack}"
            )
        _check_features(features)
        trained_speed = _check_max_speed(action.get("max_speed", MAX_SPEED))
        speed = trained_speed if max_speed is None else _check_max_speed(max_speed)
    except PolicyFileError as err:
        raise PolicyFileError(f"{header_path}: {err}") from None
    if header["version"] >= 3 and "perception" not in header:
        raise PolicyFileError(
            f"{header_path} lacks 'perception' (the perception options it was trained behind)"
        )
    perception = header.get("perception", LEGACY_PERCEPTION)
    try:
        perception = _check_perception(perception)
    except PolicyFileError as err:
        raise PolicyFileError(f"{header_path}: {err}") from None
    if header["version"] < 5:
        perception = {**BEFORE_VERSION_5, **perception}
    if header["version"] < 6:
        perception = {**BEFORE_VERSION_6, **perception}
    if header["version"] < 7:
        perception = {**BEFORE_VERSION_7, **perception}
    if not isinstance(header.get("weights_sha256"), str):
        raise PolicyFileError(
            f"{header_path} has no weights_sha256 (the checksum of {arrays_path.name})"
        )
    raw = arrays_path.read_bytes()
    if hashlib.sha256(raw).hexdigest() != header.get("weights_sha256"):
        raise PolicyFileError(
            f"{arrays_path} does not match the checksum in {header_path} (corrupt or replaced)"
        )
    try:
        with np.load(arrays_path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError) as err:
        raise PolicyFileError(f"cannot read policy arrays {arrays_path}: {err}") from None
    n_layers = len(header.get("net_arch", [])) + 1
    missing = [
        k
        for k in ["obs_scale", "log_std"] + [f"{p}{i}" for i in range(n_layers) for p in "wb"]
        if k not in arrays
    ]
    if missing:
        raise PolicyFileError(f"{arrays_path} lacks arrays {missing}")
    weights = [(arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(n_layers)]
    widths = [int(np.shape(w)[0]) for w, _ in weights[:-1]]
    if widths != header.get("net_arch"):
        raise PolicyFileError(
            f"{header_path} says net_arch {header.get('net_arch')}, {arrays_path.name} holds "
            f"hidden layers of {widths}"
        )
    return NumpyMlpPolicy(
        weights,
        arrays["log_std"],
        arrays["obs_scale"],
        activation=header.get("activation", "tanh"),
        action_low=float(action.get("low", -1.0)),
        action_high=float(action.get("high", 1.0)),
        header=header,
        rng=rng,
        frame_stack=list(lags),
        features=features,
        shield=trained_shield if shield is None else bool(shield),
        max_speed=speed,
        perception=perception,
    )


def save_policy(
    path: str | Path,
    weights: list[tuple[np.ndarray, np.ndarray]],
    log_std: np.ndarray,
    obs_scale: np.ndarray,
    activation: str,
    training: dict[str, Any],
    frame_stack: int | list[int] | tuple[int, ...] = 1,
    features: str = "raw",
    shield: bool = False,
    max_speed: float = MAX_SPEED,
    perception: dict[str, float | None] | None = None,
) -> tuple[Path, Path]:
    """Write a policy pair; returns (header, arrays) paths. Float32 keeps it small.
    ``frame_stack``: a number of latest observations or a list of lags (:func:`frame_lags`);
    ``shield``: the policy runs behind :mod:`controllers.safety`'s shield by default;
    ``max_speed``: the training env's ``robot.max_speed`` [m/s]; ``perception``: the
    options of the perception wrapper it was trained behind, best all of them
    (:func:`perception.wrapper.resolved_options`; none: evaluated behind the defaults of the
    day). Unknown options and bad values are refused here, not when the policy is run."""
    header_path, arrays_path = _pair(Path(path))
    try:
        perception = check_options(perception or {})
    except ValueError as err:
        raise PolicyFileError(str(err)) from None
    lags = frame_lags(frame_stack)
    _check_features(features)
    max_speed = _check_max_speed(max_speed)
    _check_shapes(
        [(np.asarray(w), np.asarray(b)) for w, b in weights],
        np.asarray(log_std),
        np.asarray(obs_scale),
        len(lags),
        features,
    )
    arrays_path.parent.mkdir(parents=True, exist_ok=True)
    # Any values: mypy would match an array in **arrays against savez's allow_pickle flag.
    arrays: dict[str, Any] = {"obs_scale": np.asarray(obs_scale, np.float32)}
    arrays["log_std"] = np.asarray(log_std, np.float32)
    for i, (w, b) in enumerate(weights):
        arrays[f"w{i}"] = np.asarray(w, np.float32)
        arrays[f"b{i}"] = np.asarray(b, np.float32)
    np.savez_compressed(arrays_path, **arrays)
    header = {
        "format": FORMAT,
        "version": VERSION,
        "obs_size": O.SIZE,
        "frame_stack": len(lags),
        "frame_lags": list(lags),
        "features": features,
        "net_arch": [int(w.shape[0]) for w, _ in weights[:-1]],
        "activation": activation,
        "shield": bool(shield),
        "action": {
            "size": ACTION_SIZE,
            "low": -1.0,
            "high": 1.0,
            "meaning": "forward and turn commands; the env scales them to its speed limits",
            "max_speed": max_speed,
        },
        "perception": perception,
        "weights_sha256": hashlib.sha256(arrays_path.read_bytes()).hexdigest(),
        "training": training,
    }
    header_path.write_text(json.dumps(header, indent=2) + "\n")
    return header_path, arrays_path
