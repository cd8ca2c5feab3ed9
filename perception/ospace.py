"""Where a group's o-space is, from where its members stand and which way they face.

A vote detector (:mod:`perception.groups`) puts the o-space centre where the members'
forward votes meet; that is what finds groups, but one vote per person at a fixed stride
misplaces the centre by 0.1-0.3 m, and a joining spot beside the centre inherits the error
doubled. Once the members are known, their positions (accurate to a few centimetres from
depth) say more than their estimated orientations:

* **Three or more members** stand on the p-space ring round the o-space (Kendon): the centre
  is the centre of the circle through them (algebraic least-squares fit), kept when the
  members face it (all but one: someone seen from behind has the poorest orientation).
* **Two members** are told apart by the angle between their facings
  (:func:`fjoin_env.formations.facings_apart_deg`): opposed (``FACE_TO_FACE_FROM_DEG`` or
  more, as :func:`fjoin_env.formations.recognise` says), the centre is between them; at
  right angles (L-shaped), it closes the square: on their bisector, half their distance
  from their midpoint, on the side they face; side by side (facings at most
  ``SIDE_BY_SIDE_WITHIN_DEG`` apart), it is the shared space ``SIDE_BY_SIDE_DEPTH`` in front
  of their midpoint, square to the line through them.

A ring that does not fit (wider than ``MAX_RING``, members facing away from it) or a pair's
centre far from the votes' keeps the detector's centre.
"""

from __future__ import annotations

import math

import numpy as np

from fjoin_env.formations import FACE_TO_FACE_FROM_DEG, facings_apart_deg

# [m] shared space in front of a side-by-side pair. Pairs keep 0.45-0.65 m, and nothing seen
# tells which: erring deep puts the joining spot a little too far out (polite), erring
# shallow puts it inside the o-space (an intrusion), so the estimate sits in the deep half.
SIDE_BY_SIDE_DEPTH = 0.6
MAX_RING = 2.5  # [m] a fitted ring wider than this is not a conversation circle
FACING_LIMIT = math.radians(60.0)  # [rad] members must face the fitted centre within this
MAX_SHIFT = 0.8  # [m] a pair's centre this far from the votes' is not trusted
# [deg] facings this close make a side-by-side pair, not an L. Pairs side by side turn 20-40
# deg to each other, L-shaped ones 90, and estimated facings are 10-20 deg off; recognise's
# 45 deg reads many a side-by-side pair as an L, whose centre, half their distance out, puts
# the spot 0.3-0.4 m inside the o-space, where the opposite mistake puts it 0.1-0.2 m out.
SIDE_BY_SIDE_WITHIN_DEG = 65.0


def ospace_center(
    xy: np.ndarray,
    yaw: np.ndarray,
    votes_center: np.ndarray,
    side_by_side_within_deg: float = SIDE_BY_SIDE_WITHIN_DEG,
) -> np.ndarray:
    """The o-space centre (2,) of a group with members at ``xy`` (n, 2) facing ``yaw`` (n,).

    ``votes_center`` is the detector's estimate; it is returned unchanged when the geometry
    cannot do better (one member, a degenerate fit, members not facing the fitted centre).
    A pair whose facings are at most ``side_by_side_within_deg`` apart is side by side.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    votes_center = np.asarray(votes_center, dtype=float).reshape(2)
    if len(xy) != len(yaw):
        raise ValueError(f"{len(xy)} positions but {len(yaw)} orientations")
    if len(xy) < 2 or not (np.isfinite(xy).all() and np.isfinite(yaw).all()):
        return votes_center
    if len(xy) == 2:
        # Which of the three pair shapes, and on which side, is all the facings decide; a
        # pair's centre far from the votes means they decided wrong.
        pair_center = _pair_center(xy, yaw, side_by_side_within_deg)
        if math.hypot(*(pair_center - votes_center)) > MAX_SHIFT:
            return votes_center
        return pair_center
    center = _ring_center(xy)
    if center is None or not _faced(xy, yaw, center):
        return votes_center
    return center


def _pair_center(xy: np.ndarray, yaw: np.ndarray, side_by_side_within_deg: float) -> np.ndarray:
    midpoint = xy.mean(axis=0)
    facing = np.array([np.cos(yaw).sum(), np.sin(yaw).sum()])
    between = facings_apart_deg(yaw)
    if between >= FACE_TO_FACE_FROM_DEG:
        return midpoint
    # Side by side and L-shaped, the centre lies off the members' line on the side they face;
    # the line itself (from positions) gives that direction better than their facings do.
    line = xy[1] - xy[0]
    normal = np.array([-line[1], line[0]])
    normal /= max(1e-9, float(np.hypot(*normal)))
    if normal @ facing < 0.0:
        normal = -normal
    if between <= side_by_side_within_deg:
        return midpoint + SIDE_BY_SIDE_DEPTH * normal
    # L-shaped: the members and the centre make a right isosceles triangle.
    return midpoint + 0.5 * float(np.hypot(*line)) * normal


def _ring_center(xy: np.ndarray) -> np.ndarray | None:
    # Kasa's fit: x^2 + y^2 = 2 a x + 2 b y + c, linear in (a, b, c).
    design = np.column_stack([2.0 * xy, np.ones(len(xy))])
    target = (xy**2).sum(axis=1)
    (a, b, c), _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    if rank < 3:  # people in a line stand on no circle
        return None
    radius2 = c + a * a + b * b
    if not np.isfinite(radius2) or radius2 <= 0.0 or radius2 > MAX_RING**2:
        return None
    return np.array([a, b])


def _facing_off(xy: np.ndarray, yaw: np.ndarray, center: np.ndarray) -> np.ndarray:
    """How far [rad, 0..pi] each person at ``xy`` facing ``yaw`` is turned from ``center``."""
    rel = center - xy
    return np.abs(np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - yaw))))


def _faced(xy: np.ndarray, yaw: np.ndarray, center: np.ndarray) -> bool:
    off = _facing_off(xy, yaw, center)
    # Someone standing on the centre faces nowhere in particular: ignore them. One member of
    # a larger group may be seen from behind, where orientation estimates are poorest.
    near = np.hypot(*(center - xy).T) < 0.2
    facing = int(np.count_nonzero((off <= FACING_LIMIT) | near))
    return facing >= len(xy) - 1


RING_FIT_RMS = 0.15  # [m] members of one circle stand this close to a common ring
ABSORB_FACING = math.radians(45.0)  # [rad] a joiner of the ring must face its centre this well
# [m] a joiner of the ring stands at most this far from its nearest member: circles space
# their members about a metre apart, and three people always lie on some circle, so a pair
# and anyone facing roughly their way from across the room would otherwise make a ring
ABSORB_REACH = 2.0


def absorb(
    xy: np.ndarray,
    yaw: np.ndarray,
    members: list[int],
    others: list[list[int]],
    side_by_side_within_deg: float = SIDE_BY_SIDE_WITHIN_DEG,
) -> list[int]:
    """``members`` grown by those ``others`` (groups or single people, lists of indices into
    ``xy``) that stand on one ring with them and face its centre.

    The vote detector splits a wide circle seen from one side (the far members' votes miss
    the near ones'); a ring fit over the union, with everyone facing its centre, joins the
    pieces again. Someone near the group facing away never joins, nor anyone farther than
    ``ABSORB_REACH`` from every member. A pair is grown only by people who also face the
    pair's own o-space centre (``side_by_side_within_deg`` as in :func:`ospace_center`).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    grown = list(members)
    for part in others:
        joining = [m for m in part if m not in grown]
        union = grown + joining
        if len(union) < 3 or not joining:
            continue
        gaps = np.hypot(*(xy[joining][:, None, :] - xy[grown][None, :, :]).transpose(2, 0, 1))
        if float(gaps.min()) > ABSORB_REACH:
            continue
        if len(grown) == 2 and not _faces_pair(xy, yaw, grown, joining, side_by_side_within_deg):
            continue
        center = _ring_center(xy[union])
        if center is None:
            continue
        rel = xy[union] - center
        dist = np.hypot(rel[:, 0], rel[:, 1])
        if float(np.sqrt(np.mean((dist - dist.mean()) ** 2))) > RING_FIT_RMS:
            continue
        if np.all(_facing_off(xy[union], yaw[union], center) <= ABSORB_FACING):
            grown = union
    return grown


def _faces_pair(
    xy: np.ndarray,
    yaw: np.ndarray,
    pair: list[int],
    joining: list[int],
    side_by_side_within_deg: float,
) -> bool:
    # Any three people lie on a circle, and the one through a pair and someone standing
    # 0.7-1.3 m off their ring, turned 60 deg or more from their o-space, is often faced by
    # all three within ABSORB_FACING (seeds 5181, 30031, 30035: the robot joined the wrong
    # triangle). The pair's own centre, from their facings, tells the two apart.
    center = _pair_center(xy[pair], yaw[pair], side_by_side_within_deg)
    return bool(np.all(_facing_off(xy[joining], yaw[joining], center) <= ABSORB_FACING))
