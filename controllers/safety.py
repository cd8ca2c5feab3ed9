"""The clearance shield: the last word on any controller's forward command.

A learned policy drives by approximating an expert; where it errs worst is where the expert
is most abrupt: stopping short of someone in the way. The scripted controller never drives on
when the next ``LOOKAHEAD_TIME`` of driving would bring its centre within
``PERSON_CLEARANCE`` of a person or ``OBSTACLE_CLEARANCE`` of an obstacle point it sees
(:func:`clear_ahead`). The shield applies that same check, on the same vector observation
(:mod:`fjoin_env.observation`), to anyone else's action (:func:`shield_action`): a forward
command that fails it becomes zero, the turn is left alone, so the controller itself still
has to find the way round. This is *shielding* in the safe-RL sense (Alshiekh et al., 2018):
it only ever removes forward motion, so it cannot steer a policy anywhere, only stop it.
"""

from __future__ import annotations

import math

import numpy as np

from fjoin_env import observation as O

LOOKAHEAD_TIME = 0.4  # [s] of driving checked for clearance before moving forward
PERSON_CLEARANCE = 0.52  # [m] robot centre to a person's centre (0.25 + 0.22 + margin)
OBSTACLE_CLEARANCE = 0.3  # [m] robot centre to the nearest point of an obstacle
MAX_SPEED = 0.6  # [m/s] the forward speed a command of 1 asks for (the env's default limit)


def clear_ahead(obs: np.ndarray, speed: float) -> bool:
    """Whether driving on at ``speed`` [m/s] for ``LOOKAHEAD_TIME`` keeps clear of everyone
    and everything seen in the observation (robot frame; the robot's current speed counts if
    it is faster, since it cannot stop at once)."""
    ahead = max(speed, float(obs[O.VELOCITY.start])) * LOOKAHEAD_TIME
    people = obs[O.PEOPLE].reshape(O.N_PEOPLE, O.PERSON_FIELDS)
    obstacles = obs[O.OBSTACLES].reshape(O.N_OBSTACLES, O.OBSTACLE_FIELDS)
    points = [(p[0], p[1], PERSON_CLEARANCE) for p in people if p[5] > 0.5]
    points += [(p[0], p[1], OBSTACLE_CLEARANCE) for p in obstacles if p[2] > 0.5]
    for px, py, clearance in points:
        if math.hypot(px - ahead, py) < clearance and px > 0.0:
            return False
    return True


def shield_action(obs: np.ndarray, action: np.ndarray, max_speed: float = MAX_SPEED) -> np.ndarray:
    """``action`` (forward, turn) with the forward command zeroed where :func:`clear_ahead`
    fails; a copy, as float32. ``obs`` is the raw 65-value observation the action answers."""
    shielded = np.array(action, dtype=np.float32).reshape(2)
    if shielded[0] > 0.0 and not clear_ahead(obs, float(shielded[0]) * max_speed):
        shielded[0] = 0.0
    return shielded


def shield_actions(
    observations: np.ndarray, actions: np.ndarray, max_speed: float = MAX_SPEED
) -> np.ndarray:
    """:func:`shield_action` over a batch: ``(n, 65)`` observations, ``(n, 2)`` actions;
    ``max_speed`` [m/s] is the env's ``robot.max_speed``, what a forward command of 1 asks."""
    obs = np.asarray(observations, dtype=np.float64).reshape(-1, O.SIZE)
    acts = np.asarray(actions, dtype=np.float32).reshape(-1, 2)
    if len(obs) != len(acts):
        raise ValueError(f"{len(obs)} observations but {len(acts)} actions")
    if not len(obs):
        return acts
    return np.stack([shield_action(o, a, max_speed) for o, a in zip(obs, acts)])
