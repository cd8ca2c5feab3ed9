"""The scripted controller as the oracle: stopping distance, approach side, no o-space entry."""

import math

import numpy as np
import pytest

import fjoin_env
from controllers.scripted import Memory, ScriptedJoinController
from fjoin_env import observation as O
from fjoin_env.env import JoinEnv


def episode(kind: str, seed: int, env=None, **scene) -> dict:
    env = env or JoinEnv(config={"scene": {"formations": [kind], **scene}})
    controller = ScriptedJoinController()
    obs, info = env.reset(seed=seed)
    state = None
    for _ in range(600):
        action, state = controller.predict(obs, state)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break
    return info


@pytest.mark.parametrize("kind", fjoin_env.FORMATIONS)
@pytest.mark.parametrize("seed", [0, 1])
def test_joins_every_formation_from_the_joining_side(kind, seed):
    info = episode(kind, seed)
    assert info["success"] and not info["collision"]
    assert info["ospace_intrusion_steps"] == 0
    # It stops at the group's own spacing: the spot's distance to the o-space centre.
    assert info["stopping_distance_error"] < 0.1
    # And arrives radially, from the joining side.
    assert info["approach_angle_deg"] < 20.0


def test_goes_round_a_group_it_starts_behind():
    # Seeds whose start is on the far side of the group from its spot.
    far = []
    for seed in range(40):
        env = JoinEnv(config={"scene": {"formations": ["side-by-side"], "outliers": [0, 0]}})
        env.reset(seed=seed)
        if abs(env.view_angle) > 60 and env.view_angle > 0:
            far.append(seed)
        if len(far) == 2:
            break
    assert far
    for seed in far:
        info = episode("side-by-side", seed, outliers=[0, 0])
        assert info["success"] and info["ospace_intrusion_steps"] == 0


@pytest.mark.parametrize("detours", [True, False])
def test_a_robot_that_stays_stuck_goes_round_the_other_way(detours):
    """Barely moving for STUCK_STEPS on its way round (a dead end), it takes the other way
    round, unless built with ``detours=False`` (the PPO teacher's option)."""
    from controllers.scripted import STUCK_STEPS

    env = JoinEnv(config={"scene": {"formations": ["side-by-side"], "outliers": [0, 0]}})
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        if env.view_angle > 60:  # behind the group: it has to go round
            break
    assert env.view_angle > 60
    controller = ScriptedJoinController(detours=detours)
    obs[O.VELOCITY] = 0.0  # standing, as if held where it is
    state = None
    for _ in range(STUCK_STEPS + 2):
        _, state = controller.predict(obs, state)
    memory = state[0]
    assert memory.side != 0.0  # going round
    if detours:
        assert memory.detour_steps > 0 and memory.detour_side == -memory.side
    else:
        assert memory.detour_steps == 0 and memory.steps_stuck == STUCK_STEPS + 2


def test_searches_when_the_group_is_not_seen():
    obs = np.zeros(O.SIZE, dtype=np.float32)
    action, state = ScriptedJoinController().predict(obs)
    assert action[0] == 0.0 and action[1] != 0.0 and isinstance(state[0], Memory)


def test_batches_and_bad_shapes():
    controller = ScriptedJoinController()
    actions, state = controller.predict(np.zeros((3, O.SIZE), dtype=np.float32))
    assert actions.shape == (3, 2) and len(state) == 3
    with pytest.raises(ValueError, match="observations"):
        controller.predict(np.zeros(7))
    with pytest.raises(ValueError, match="NaN"):
        controller.predict(np.full(O.SIZE, np.nan))


def _lost_group(spot: tuple[float, float], center: tuple[float, float]):
    """A controller that saw a group (its spot and centre in the robot frame) and now sees
    nothing: the controller, its state and the empty observation."""
    controller = ScriptedJoinController()
    seen = np.zeros(O.SIZE, dtype=np.float32)
    seen[O.SPOT_KNOWN] = 1.0
    seen[0:2], seen[2:4], seen[4:6] = spot, (1.0, 0.0), center
    _, state = controller.predict(seen)
    return controller, state, np.zeros(O.SIZE, dtype=np.float32)


def test_dead_reckons_a_lost_group():
    controller, state, lost = _lost_group((2.0, 1.0), (3.0, 1.0))
    action, state = controller.predict(lost, state)
    # It turns toward where the group was (to its left).
    assert action[1] > 0 and math.isclose(state[0].center[1], 1.0, abs_tol=0.05)


def test_walks_to_a_new_viewpoint_after_a_fruitless_full_turn():
    controller = ScriptedJoinController()
    obs = np.zeros(O.SIZE, dtype=np.float32)
    obs[O.VELOCITY.start + 1] = 0.72  # turning in place, as the search does
    state, forward = None, []
    for _ in range(120):
        action, state = controller.predict(obs, state)
        forward.append(float(action[0]))
    # A full turn (2 pi / 0.72 rad/s = 87 steps) in place, then it walks.
    assert max(forward[:80]) == 0.0 and max(forward[80:]) > 0.5


def test_looks_round_when_the_group_is_not_where_it_was_last_seen():
    # Found on seed 5084: on its spot, the robot lost the pair beside it from view. Turning
    # toward the remembered bearing and overshooting it, back and forth, it never looked round.
    controller, state, lost = _lost_group((0.05, 0.0), (0.8, 0.0))
    turns, forward = [], []
    for _ in range(120):
        action, state = controller.predict(lost, state)
        turns.append(float(action[1]))
        forward.append(float(action[0]))
        lost[O.VELOCITY.start + 1] = action[1] * controller.max_turn_rate
    # One way round in place (a full turn at 0.72 rad/s is 87 steps), then a new viewpoint.
    assert min(turns[:80]) > 0.5 and max(forward[:80]) == 0.0 and max(forward[80:]) > 0.5


def _round_the_group(outlier_xy: tuple[float, float]) -> float:
    """How far from the o-space centre the controller heads when it must go round a group
    (centre 3 m ahead, spot 60 deg round its far side) with someone not in the group at
    ``outlier_xy``; returns that distance."""
    obs = np.zeros(O.SIZE, dtype=np.float32)
    cx, cy = 3.0, 0.0
    obs[0:2] = cx + 0.8 * math.cos(math.pi / 3), cy + 0.8 * math.sin(math.pi / 3)
    obs[2:4], obs[4:6], obs[O.SPOT_KNOWN] = (1.0, 0.0), (cx, cy), 1.0
    people = [
        (cx + 0.8 * math.cos(2 * math.pi / 3), cy + 0.8 * math.sin(2 * math.pi / 3), 1.0),
        (cx + 0.8, cy, 1.0),
        (*outlier_xy, 0.0),
    ]
    slots = obs[O.PEOPLE].reshape(O.N_PEOPLE, O.PERSON_FIELDS)
    for slot, (x, y, member) in zip(slots, people):
        slot[:] = (x, y, 1.0, 0.0, member, 1.0)
    obs[O.PEOPLE] = slots.reshape(-1)
    (tx, ty), final, radial = ScriptedJoinController().plan(obs)
    assert not final and not radial
    return math.hypot(tx - cx, ty - cy)


def test_goes_round_outside_someone_standing_close_to_a_member():
    # Safe circle: 0.8 m spot radius + 1 m. Someone 0.9 m from the member at 120 deg, on
    # that circle and on the way round: squeezing between them is a dead end, so the way
    # round passes outside them (their 1.7 m + 0.8 m).
    beside = (3.0 + 1.7 * math.cos(2 * math.pi / 3), 1.7 * math.sin(2 * math.pi / 3))
    assert math.isclose(_round_the_group(beside), 2.5, abs_tol=1e-6)
    # Someone with room to pass between them and the group, or not on the way, changes
    # nothing.
    roomy = (3.0 + 2.4 * math.cos(5 * math.pi / 6), 2.4 * math.sin(5 * math.pi / 6))
    behind = (3.0 + 1.7 * math.cos(-2 * math.pi / 3), 1.7 * math.sin(-2 * math.pi / 3))
    assert math.isclose(_round_the_group(roomy), 1.8, abs_tol=1e-6)
    assert math.isclose(_round_the_group(behind), 1.8, abs_tol=1e-6)


@pytest.mark.slow
def test_joins_on_perception():
    from perception.wrapper import PerceptionObservation

    # The evaluation's first twelve episodes (seed k is formation k mod 6). On 200 episodes
    # the controller joins 92 % on perception, 9 of these 12 with the shipped models: the
    # floor leaves a miss of margin; a collision or an o-space intrusion is never allowed.
    infos = []
    for seed in range(12):
        kind = fjoin_env.FORMATIONS[seed % len(fjoin_env.FORMATIONS)]
        config = {"scene": {"formations": [kind]}}
        env = PerceptionObservation(JoinEnv(observation="ego", config=config))
        infos.append(episode(kind, seed, env=env))
    assert not any(i["collision"] for i in infos)
    assert all(i["ospace_intrusion_steps"] == 0 for i in infos)
    joined = [i for i in infos if i["success"]]
    assert len(joined) >= 8, [i["formation"] for i in infos if not i["success"]]
    assert all(i["stopping_distance_error"] < 0.25 for i in joined)


def test_close_in_a_few_centimetres_off_the_spots_ray_is_on_it():
    # Centre 1.4 m ahead; a spot 8 deg round from the robot's side lies on a ray passing
    # 0.19 m beside the robot (outside the 6 deg cone): it runs in instead of turning back to
    # the safe circle (it dithered there beside a table). 35 deg round is not on the ray.
    def radial(degrees_round: float) -> bool:
        obs = np.zeros(O.SIZE, dtype=np.float32)
        a = math.pi - math.radians(degrees_round)
        obs[0:2] = 1.4 + 0.55 * math.cos(a), 0.55 * math.sin(a)
        obs[2:4], obs[4:6], obs[O.SPOT_KNOWN] = (1.0, 0.0), (1.4, 0.0), 1.0
        return ScriptedJoinController().plan(obs)[2]

    assert radial(0.0) and radial(8.0) and radial(-8.0)
    assert not radial(35.0) and not radial(-35.0)


def test_keeps_turning_the_way_it_turns_toward_a_heading_behind_it():
    # Group 3 m behind, its spot 2 m behind: the way there starts at the point 1 m behind,
    # 10 deg to the left. Turning right already, it keeps turning right: turning back to the
    # left whenever the heading crossed behind it, it turned to and fro beside a circle of six
    # until it gave up the way round (seed 5016).
    def turn(turning: float) -> float:
        obs = np.zeros(O.SIZE, dtype=np.float32)
        obs[0:2], obs[2:4], obs[4:6] = (-2.0, 0.18), (-1.0, 0.0), (-3.0, 0.18)
        obs[O.SPOT_KNOWN] = 1.0
        obs[O.VELOCITY.start + 1] = turning
        action, _ = ScriptedJoinController().predict(obs)
        assert action[0] == 0.0  # no driving off with the way behind
        return float(action[1])

    assert turn(-0.6) < 0.0 and turn(0.6) > 0.0 and turn(0.0) > 0.0


def test_turning_round_on_the_spot_is_not_being_stuck():
    # Kept turning the long way round (a push can start it that way), the robot turned on
    # the spot for longer than STUCK_STEPS; taken for a dead end, the detour that set off put
    # the heading behind it again, over and over (seed 5102: 36 s).
    from controllers.scripted import STUCK_STEPS

    obs = np.zeros(O.SIZE, dtype=np.float32)
    obs[0:2], obs[2:4], obs[4:6] = (-2.0, 0.18), (-1.0, 0.0), (-3.0, 0.18)
    obs[O.SPOT_KNOWN] = 1.0
    obs[O.VELOCITY.start + 1] = 0.6  # turning in place
    controller, state = ScriptedJoinController(), None
    for _ in range(STUCK_STEPS + 2):
        _, state = controller.predict(obs, state)
    assert state[0].steps_stuck == 0 and state[0].detour_steps == 0
