"""World-frame F-formation detection: every group, the singletons and each o-space centre.

Input: people's ground positions and facing directions ``(x, y, theta)`` (world frame, or any
ground frame whose unit ``metres_per_unit`` states, e.g. 0.01 for centimetres). Output: a
:class:`GroupDetection` with the groups (indices into the input, size >= 2), their o-space
centres and ring radii (in the input's units) and the singletons. :func:`detect` handles one
frame; :class:`GroupTracker` a stream, with temporal smoothing.

GCFF (Setti et al. 2015) lets each person vote for an o-space centre a fixed stride in front
of them; people whose votes agree and whose view of the centre is not blocked by another
person form a group (graph cuts with a label cost, alternating with re-estimating centres).
Two methods build on that idea here (``docs/groups.md`` has the details and the measurements):

``"affinity"`` (default)
    A pairwise model of "these two share an F-formation": a logistic regression over GCFF's
    evidence made robust (the two people's votes compared at three strides, their facing errors
    beyond half the orientation quantum, whether a third person stands between them, their
    best shared o-space, their neighbourhood), each also computed with a smoothed facing.
    Groups are the correlation clustering of the pair logits; the tracker averages logits over
    frames. The weights are *fitted* on recorded, annotated groups (:data:`AFFINITY` stores
    them with the frames they saw). The centre is the vote model's fit to the members.
``"votes"``
    A facility-location vote model with parameters in metres: a person's cost for a centre
    separates distance (a stride range) and direction (a dead zone of half the orientation
    quantum, so four-direction orientations cost nothing up to 45 deg), optionally GCFF's vote
    distance, a common ring radius and "looking at a member" (a head turned to the speaker).
    Candidate centres are votes at several strides and orientation samples plus near pairs'
    mean votes; ``group_cost * #groups + sum_i min(outlier_cost, cost_i)`` is minimised by
    greedy add / drop / swap local search alternating with Levenberg-Marquardt centre fits, as
    GCFF alternates; visibility closes centres another person blocks. The tracker offers last
    frame's groups at a discount.

Orientation quantisation (CoffeeBreak's four directions) is detected from the angles
(:func:`orientation_quantum`) or set in :class:`GroupParams`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

from fjoin_env.geometry import wrap_angles

QUANTA = (math.pi / 2.0, math.pi / 4.0)  # [rad] lattices an "auto" orientation_quantum checks
_QUANTUM_TOL = 1e-6  # [rad]
_INF = 1e12  # cost of a blocked centre: larger than any opening or outlier cost


@dataclass(frozen=True)
class GroupParams:
    """Settings of the detector. Lengths in metres, angles in radians, costs unitless.

    Costs are squared normalised residuals; ``outlier_cost`` is the unit they are compared
    with, so only the ratios to it matter.
    """

    stride_min: float = 0.30  # [m] closest a member stands to its o-space centre
    stride_max: float = 0.90  # [m] farthest a member stands from its o-space centre
    radial_sigma: float = 0.20  # [m] softness of the stride range's edges
    angle_sigma: float = 0.60  # [rad] facing error (beyond the dead zone) costing 1
    angle_tolerance: float = 0.0  # [rad] facing error that costs nothing (head turns, noise)
    ring_sigma: float | None = None  # [m] spread of members' distances to their centre; None: off
    vote_sigma: float | None = None  # [m] distance of the centre from the vote sector; None: off
    gaze_cost: float | None = None  # cost of a facing explained by looking at a member; None: off
    orientation_quantum: float | Literal["auto"] | None = "auto"  # [rad] lattice step or none
    outlier_cost: float = 1.0  # cost of a person in no group
    group_cost: float = 1.0  # cost of opening a group (GCFF's MDL)
    block_radius: float = 0.20  # [m] half-width of a person who blocks another's view
    block_ratio: float | None = None  # GCFF's visibility instead: distance ratio that blocks
    block_cone: float = 0.7227  # [rad] GCFF's visibility cone (cos 0.75), with block_ratio
    n_strides: int = 3  # candidate votes per person and orientation sample
    n_angle_samples: int = 3  # orientation samples per person (odd: includes theta itself)
    pair_reach: float = 2.2  # [m] pairs closer than this propose their mean vote
    max_iterations: int = 6  # alternations of labelling and centre fitting
    facing_memory: float = 0.0  # tracker: weight of the past in each person's smoothed facing
    keep_discount: float = 0.5  # tracker: share of group_cost a group kept from last frame saves
    stick_bonus: float = 0.3  # tracker: cost a former member saves by staying with its group
    match_gate: float = 0.6  # [m] tracker: farthest a person moves between frames and keeps history

    def __post_init__(self) -> None:
        if not 0.0 <= self.stride_min < self.stride_max:
            raise ValueError(
                f"need 0 <= stride_min < stride_max, got {self.stride_min}, {self.stride_max}"
            )
        for name in ("radial_sigma", "angle_sigma", "outlier_cost", "block_radius", "pair_reach"):
            if not getattr(self, name) > 0:
                raise ValueError(f"GroupParams.{name} must be > 0, got {getattr(self, name)}")
        if self.group_cost < 0:
            raise ValueError(f"GroupParams.group_cost must be >= 0, got {self.group_cost}")
        if self.n_strides < 1 or self.n_angle_samples < 1 or self.max_iterations < 1:
            raise ValueError("n_strides, n_angle_samples and max_iterations must be >= 1")
        if not 0.0 <= self.keep_discount <= 1.0:
            raise ValueError(f"keep_discount must be in [0, 1], got {self.keep_discount}")
        if self.block_ratio is not None and not self.block_ratio > 1.0:
            raise ValueError(f"GroupParams.block_ratio must be > 1 or None, got {self.block_ratio}")
        if self.gaze_cost is not None and self.gaze_cost < 0:
            raise ValueError(f"GroupParams.gaze_cost must be >= 0 or None, got {self.gaze_cost}")
        for name in ("ring_sigma", "vote_sigma"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"GroupParams.{name} must be > 0 or None, got {value}")
        if not 0.0 <= self.angle_tolerance < math.pi:
            raise ValueError(f"angle_tolerance must be in [0, pi), got {self.angle_tolerance}")
        if not 0.0 <= self.facing_memory < 1.0:
            raise ValueError(f"facing_memory must be in [0, 1), got {self.facing_memory}")
        if self.stick_bonus < 0 or self.match_gate <= 0:
            raise ValueError("stick_bonus must be >= 0 and match_gate > 0")
        q = self.orientation_quantum
        if not (q is None or q == "auto" or (isinstance(q, (int, float)) and 0 <= q < math.pi)):
            raise ValueError(f"orientation_quantum must be None, 'auto' or in [0, pi), got {q!r}")

    def with_updates(self, **changes: float) -> GroupParams:
        """A copy with some settings changed."""
        return replace(self, **changes)


@dataclass
class DetectedGroup:
    """One detected F-formation."""

    members: np.ndarray  # indices into the frame's people, sorted
    center: np.ndarray  # (2,) o-space centre in the input's units
    radius: float  # members' mean distance to the centre, in the input's units
    cost: float  # unitless, lower is stronger: votes, the members' summed cost for the centre;
    # affinity, minus the summed pair logits (with bias) inside the group


@dataclass
class GroupDetection:
    """Everything found in one frame."""

    groups: list[DetectedGroup]
    singletons: np.ndarray  # indices of people in no group
    labels: np.ndarray  # (n,) group index per person, -1 for singletons
    energy: float
    quantum: float  # [rad] orientation quantum used (0: continuous)

    def member_lists(self, ids: np.ndarray | None = None) -> list[list[int]]:
        """Groups as lists of indices, or of ``ids[index]`` when ids are given."""
        if ids is None:
            return [[int(k) for k in g.members] for g in self.groups]
        ids = np.asarray(ids)
        return [[int(ids[k]) for k in g.members] for g in self.groups]


def orientation_quantum(theta: np.ndarray) -> float:
    """The coarsest of ``QUANTA`` on whose lattice every angle lies, else 0 (continuous).

    Needs at least two angles: one angle on a lattice proves nothing.
    """
    theta = np.asarray(theta, dtype=float)
    if theta.size < 2:
        return 0.0
    for q in QUANTA:
        off = np.abs(wrap_angles(theta - q * np.round(theta / q)))
        if np.all(off < _QUANTUM_TOL):
            return q
    return 0.0


def _resolve_quantum(params: GroupParams, theta: np.ndarray) -> float:
    q = params.orientation_quantum
    if q == "auto":
        return orientation_quantum(theta)
    return 0.0 if q is None else float(q)


class _Frame:
    """One frame's people in metres with the cost model evaluated against candidate o-spaces.

    A candidate is a row ``(cx, cy, R)``: an o-space centre [m] and, for the ring term, the
    distance [m] its members stand from it.
    """

    def __init__(
        self,
        xy: np.ndarray,
        theta: np.ndarray,
        params: GroupParams,
        quantum: float,
        theta_slow: np.ndarray | None = None,
    ):
        self.xy = xy
        self.theta = theta
        self.facing = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        # A tracker's slowly smoothed facing: a person may face the o-space either way.
        self.theta_slow = theta_slow
        self.facing_slow = (
            None if theta_slow is None else np.stack([np.cos(theta_slow), np.sin(theta_slow)], 1)
        )
        self.p = params
        # Facing error that costs nothing: the tolerance plus half the lattice step, since a
        # quantised angle may be off by that much before any real error.
        self.dead = params.angle_tolerance + quantum / 2.0  # [rad]
        self.n = len(xy)
        self._look: np.ndarray | None = None

    def cost(self, cand: np.ndarray) -> np.ndarray:
        """``(n, m)`` cost of every person for every candidate (``_INF`` when blocked)."""
        radial, direct, gazed, blocked = self._terms(cand)
        cost = radial + (direct if gazed is None else np.minimum(direct, gazed))
        return np.where(blocked, _INF, cost)

    def _terms(
        self, cand: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """Cost parts, each ``(n, m)``: distance, facing the centre, looking at a member, blocked.

        The facing part is explained either directly (the facing points at the centre) or, with
        ``gaze_cost`` set, by looking at someone who plausibly belongs to the same o-space (a
        head turned to the speaker): then it costs ``gaze_cost`` plus the angle to that person.
        """
        p = self.p
        v = cand[None, :, :2] - self.xy[:, None, :]  # (n, m, 2) person -> centre
        r = np.hypot(v[..., 0], v[..., 1])
        radial = (
            (np.maximum(p.stride_min - r, 0.0) + np.maximum(r - p.stride_max, 0.0)) / p.radial_sigma
        ) ** 2
        if p.ring_sigma is not None:
            radial = radial + ((r - cand[None, :, 2]) / p.ring_sigma) ** 2
        ang = self._angle_error(v, r, self.facing)
        if self.facing_slow is not None:
            ang = np.minimum(ang, self._angle_error(v, r, self.facing_slow))
        direct = (ang / p.angle_sigma) ** 2
        if p.vote_sigma is not None:
            gap = v - self._sector_nearest(v, r, self.facing)
            d2 = np.sum(gap * gap, axis=-1)
            if self.facing_slow is not None:
                gap = v - self._sector_nearest(v, r, self.facing_slow)
                d2 = np.minimum(d2, np.sum(gap * gap, axis=-1))
            direct = direct + d2 / p.vote_sigma**2
        if p.block_ratio is None:
            blocked = self._blocked(v, r)
        else:
            blocked = self._shadowed(v, r, radial + direct < p.outlier_cost)
        gazed = None
        if p.gaze_cost is not None and self.n >= 2:
            plausible = (radial + direct < p.outlier_cost) & ~blocked  # (k, m)
            # (i, m, k): angle from i's facing to k, for k plausible at that centre.
            err = np.where(plausible.T[None, :, :], self.look_error[:, None, :], np.inf)
            best = np.min(err, axis=2)
            gazed = p.gaze_cost + (best / p.angle_sigma) ** 2
        return radial, direct, gazed, blocked

    @property
    def look_error(self) -> np.ndarray:
        """``(i, k)`` angle [rad] between i's facing and the direction to k, beyond the dead
        zone; infinite for k = i and for k out of ``pair_reach``."""
        if self._look is None:
            w = self.xy[None, :, :] - self.xy[:, None, :]  # (i, k, 2)
            d = np.hypot(w[..., 0], w[..., 1])
            err = self._angle_error(w, d, self.facing)
            if self.facing_slow is not None:
                err = np.minimum(err, self._angle_error(w, d, self.facing_slow))
            err[(d > self.p.pair_reach) | (d < 1e-9)] = np.inf
            self._look = err
        return self._look

    def _sector_nearest(self, v: np.ndarray, r: np.ndarray, facing: np.ndarray) -> np.ndarray:
        """Nearest point (relative to each person) of the person's vote sector to ``v``.

        The sector holds every point a stride in ``[stride_min, stride_max]`` ahead within
        the dead zone of the facing direction: GCFF's single vote, widened for noise and
        quantisation. Shapes: ``v`` (n, m, 2), ``r`` (n, m), ``facing`` (n, 2).
        """
        p = self.p
        fx, fy = facing[:, None, 0], facing[:, None, 1]
        along = v[..., 0] * fx + v[..., 1] * fy
        side = fx * v[..., 1] - fy * v[..., 0]  # > 0: the centre is to the person's left
        inside = along >= r * math.cos(self.dead)
        # Inside the angular range: the nearest point is on the ray to v, at a stride in range.
        safe_r = np.maximum(r, 1e-9)
        scale = np.minimum(np.maximum(safe_r, p.stride_min), p.stride_max) / safe_r
        q_in = v * scale[..., None]
        # Outside: the nearest point is on the nearer edge ray (facing turned by +-dead).
        c, s = math.cos(self.dead), math.sin(self.dead)
        turn = np.where(side >= 0.0, s, -s)
        ex, ey = fx * c - fy * turn, fy * c + fx * turn
        t = np.minimum(np.maximum(v[..., 0] * ex + v[..., 1] * ey, p.stride_min), p.stride_max)
        q_out = np.stack([t * ex, t * ey], axis=-1)
        return np.where(inside[..., None], q_in, q_out)

    def _angle_error(self, v: np.ndarray, r: np.ndarray, facing: np.ndarray) -> np.ndarray:
        # Angle [rad] between facing and the direction to the centre, beyond the dead zone.
        cos_err = (v[..., 0] * facing[:, None, 0] + v[..., 1] * facing[:, None, 1]) / np.maximum(
            r, 1e-9
        )
        return np.maximum(np.arccos(np.clip(cos_err, -1.0, 1.0)) - self.dead, 0.0)

    def _shadowed(self, v: np.ndarray, r: np.ndarray, plausible: np.ndarray) -> np.ndarray:
        # GCFF's visibility: seen from the centre, i stands behind k (within block_cone of the
        # same direction) and much farther out (cos * r_i / r_k > block_ratio), where k itself
        # plausibly belongs to that centre. Shapes: v, r (n, m, ...), plausible (n, m).
        if self.n < 2:
            return np.zeros_like(r, dtype=bool)
        safe = np.maximum(r, 1e-9)
        unit = v / safe[..., None]  # (n, m, 2) direction person -> centre
        cos = np.einsum("imd,kmd->imk", unit, unit)  # (i, m, k) angle between i and k at c
        ratio = safe[:, :, None] / safe.T[None, :, :]  # (i, m, k) r_i / r_k
        shadow = (cos > math.cos(self.p.block_cone)) & (cos * ratio > self.p.block_ratio)
        shadow &= plausible.T[None, :, :]
        idx = np.arange(self.n)
        shadow[idx, :, idx] = False
        return np.any(shadow, axis=2)

    def _blocked(self, v: np.ndarray, r: np.ndarray) -> np.ndarray:
        # Person k blocks i's view of centre c when k is nearer to c than i and stands within
        # block_radius of the segment i -> c (strictly between them along it).
        if self.n < 2:
            return np.zeros_like(r, dtype=bool)
        w = self.xy[None, :, :] - self.xy[:, None, :]  # (i, k, 2) i -> k
        r2 = np.maximum(r**2, 1e-12)
        along = np.einsum("imd,ikd->imk", v, w) / r2[:, :, None]  # (i, m, k) fraction of segment
        w2 = np.sum(w * w, axis=2)  # (i, k)
        perp2 = w2[:, None, :] - along**2 * r2[:, :, None]
        nearer = r.T[None, :, :] < r[:, :, None]  # (i, m, k): k nearer to c than i
        block = (along > 0.0) & (along < 1.0) & (perp2 < self.p.block_radius**2) & nearer
        idx = np.arange(self.n)
        block[idx, :, idx] = False
        return np.any(block, axis=2)

    def candidates(self) -> np.ndarray:
        """Votes at several strides and orientation samples, and near pairs' mean votes."""
        p = self.p
        strides = np.linspace(p.stride_min, p.stride_max, p.n_strides + 2)[1:-1]
        spread = max(self.dead, 0.5 * p.angle_sigma)
        offsets = (
            np.linspace(-spread, spread, p.n_angle_samples)
            if p.n_angle_samples > 1
            else np.zeros(1)
        )
        out = []
        for theta in (self.theta, self.theta_slow):
            if theta is None:
                continue
            ang = theta[:, None] + offsets[None, :]  # (n, a)
            dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (n, a, 2)
            votes = self.xy[:, None, None, :] + strides[None, None, :, None] * dirs[:, :, None, :]
            radius = np.broadcast_to(strides[None, None, :, None], votes.shape[:3] + (1,))
            out.append(np.concatenate([votes, radius], axis=-1).reshape(-1, 3))
        if self.n >= 2:
            i, j = np.triu_indices(self.n, 1)
            d = np.hypot(*(self.xy[i] - self.xy[j]).T)
            near = d < p.pair_reach
            i, j, d = i[near], j[near], d[near]
            s = np.clip(d / 2.0, p.stride_min, p.stride_max)[:, None]
            mean_vote = 0.5 * (self.xy[i] + s * self.facing[i] + self.xy[j] + s * self.facing[j])
            out.append(np.concatenate([mean_vote, s], axis=1))
            out.append(np.concatenate([0.5 * (self.xy[i] + self.xy[j]), s], axis=1))
        return np.concatenate(out, axis=0)

    def _ring(self, members: np.ndarray, centers: np.ndarray) -> np.ndarray:
        # Best common radius for members around each centre: their mean distance, in range.
        d = np.hypot(*(centers[:, None, :] - self.xy[members][None, :, :]).transpose(2, 0, 1))
        return np.clip(d.mean(axis=1), self.p.stride_min, self.p.stride_max)

    def fit(self, members: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Candidate ``(cx, cy, R)`` minimising the members' summed cost.

        The best of a few seeds (the start, the members' centroid, their mean votes at five
        strides), then Levenberg-Marquardt steps on the cost's residuals, kept while they help.
        """
        p = self.p
        xy, facing = self.xy[members], self.facing[members]
        if self.facing_slow is not None:
            slow = self.facing_slow[members]
            v0 = start[None, :2] - xy
            r0 = np.hypot(v0[:, 0], v0[:, 1])
            use_slow = (
                self._angle_error(v0[:, None], r0[:, None], slow)[:, 0]
                < (self._angle_error(v0[:, None], r0[:, None], facing)[:, 0])
            )
            facing = np.where(use_slow[:, None], slow, facing)
        strides = np.linspace(p.stride_min, p.stride_max, 5)
        centers = np.concatenate(
            [
                start[None, :2],
                xy.mean(axis=0, keepdims=True),
                (xy[None, :, :] + strides[:, None, None] * facing[None, :, :]).mean(axis=1),
            ]
        )
        seeds = np.concatenate([centers, self._ring(members, centers)[:, None]], axis=1)
        seeds = np.concatenate([start[None, :], seeds])
        cost = self.cost(seeds)[members].sum(axis=0)
        cand = seeds[int(np.argmin(cost))]
        direct_weight = np.ones(len(members))
        if p.gaze_cost is not None:
            _, direct, gazed, _ = self._terms(cand[None, :])
            if gazed is not None:
                # Members explained by their gaze at another member pull only on the distance.
                direct_weight = (direct[members, 0] <= gazed[members, 0]).astype(float)
        # Levenberg-Marquardt on the members' residuals (gaze-explained facings held fixed).
        e, jac = self._residuals(xy, facing, cand, direct_weight)
        for _ in range(8):
            jtj = jac.T @ jac
            if not np.any(e) or np.trace(jtj) < 1e-12:
                break
            lm = jtj + 1e-3 * np.trace(jtj) * np.eye(3) + 1e-9 * np.eye(3)
            trial = cand - np.linalg.solve(lm, jac.T @ e)
            trial[2] = np.clip(trial[2], p.stride_min, p.stride_max)
            e_trial, jac_trial = self._residuals(xy, facing, trial, direct_weight)
            if e_trial @ e_trial >= e @ e - 1e-9:
                break
            cand, e, jac = trial, e_trial, jac_trial
        return cand

    def _residuals(
        self, xy: np.ndarray, facing: np.ndarray, cand: np.ndarray, direct_weight: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Residuals whose squares sum to the members' cost, and their Jacobian in (cx, cy, R)."""
        p = self.p
        n = len(xy)
        v = cand[:2] - xy
        r = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-6)
        outward = v / r[:, None]  # d r / d c
        zero = np.zeros((n, 1))
        e_rad = (r - np.clip(r, p.stride_min, p.stride_max)) / p.radial_sigma
        outside = ((r < p.stride_min) | (r > p.stride_max)).astype(float) / p.radial_sigma
        rows = [np.concatenate([outside[:, None] * outward, zero], axis=1)]
        res = [e_rad]
        along = v[:, 0] * facing[:, 0] + v[:, 1] * facing[:, 1]
        side = facing[:, 0] * v[:, 1] - facing[:, 1] * v[:, 0]
        delta = np.arctan2(side, along)
        mag = np.maximum(np.abs(delta) - self.dead, 0.0)
        res.append(direct_weight * np.sign(delta) * mag / p.angle_sigma)
        active = direct_weight * (mag > 0).astype(float) / p.angle_sigma
        j_ang = active[:, None] * np.stack([-v[:, 1], v[:, 0]], axis=1) / (r**2)[:, None]
        rows.append(np.concatenate([j_ang, zero], axis=1))
        if p.ring_sigma is not None:
            res.append((r - cand[2]) / p.ring_sigma)
            rows.append(np.concatenate([outward, -np.ones((n, 1))], axis=1) / p.ring_sigma)
        if p.vote_sigma is not None:
            gap = v - self._sector_nearest(v[:, None, :], r[:, None], facing)[:, 0, :]
            dist = np.hypot(gap[:, 0], gap[:, 1])
            res.append(direct_weight * dist / p.vote_sigma)
            grad = gap / np.maximum(dist, 1e-9)[:, None] * (direct_weight * (dist > 1e-9))[:, None]
            rows.append(np.concatenate([grad, zero], axis=1) / p.vote_sigma)
        return np.concatenate(res), np.concatenate(rows)


def _facility_location(
    cost: np.ndarray, open_cost: np.ndarray, outlier: float, start: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Open a set of candidates minimising ``sum(open_cost[S]) + sum_i min(outlier, min_S cost)``.

    Greedy opening then best-improvement add / drop / swap moves until none helps.
    """
    n, m = cost.shape
    capped = np.minimum(cost, outlier)
    is_open = np.zeros(m, dtype=bool) if start is None else start.copy()

    def served(mask: np.ndarray) -> np.ndarray:
        if not np.any(mask):
            return np.full(n, outlier)
        return np.minimum(capped[:, mask].min(axis=1), outlier)

    current = served(is_open)
    energy = float(open_cost[is_open].sum() + current.sum())
    for _ in range(4 * n + 10):
        best_delta, best_move = -1e-9, None
        # Add one candidate.
        gain = np.maximum(current[:, None] - capped, 0.0).sum(axis=0)
        delta_add = open_cost - gain
        delta_add[is_open] = np.inf
        k = int(np.argmin(delta_add))
        if delta_add[k] < best_delta:
            best_delta, best_move = float(delta_add[k]), ("add", k, -1)
        # Drop one, or swap one for a closed candidate.
        for j in np.flatnonzero(is_open):
            without = is_open.copy()
            without[j] = False
            rest = served(without)
            base = float(rest.sum() - current.sum() - open_cost[j])
            if base < best_delta:
                best_delta, best_move = base, ("drop", j, -1)
            gain_j = np.maximum(rest[:, None] - capped, 0.0).sum(axis=0)
            delta_swap = base + open_cost - gain_j
            delta_swap[is_open] = np.inf
            k = int(np.argmin(delta_swap))
            if delta_swap[k] < best_delta:
                best_delta, best_move = float(delta_swap[k]), ("swap", j, k)
        if best_move is None:
            break
        kind, j, k = best_move
        if kind == "add":
            is_open[j] = True
        elif kind == "drop":
            is_open[j] = False
        else:
            is_open[j], is_open[k] = False, True
        current = served(is_open)
        energy = float(open_cost[is_open].sum() + current.sum())
    return is_open, energy


def _assign(cost: np.ndarray, is_open: np.ndarray, outlier: float) -> np.ndarray:
    """Column index of each person's open centre, -1 when being an outlier is cheaper."""
    cols = np.flatnonzero(is_open)
    if cols.size == 0:
        return np.full(cost.shape[0], -1)
    sub = cost[:, cols]
    best = np.argmin(sub, axis=1)
    ok = sub[np.arange(len(sub)), best] < outlier
    return np.where(ok, cols[best], -1)


@dataclass
class _Prior:
    """What a tracker carries into a frame: last frame's groups as current-index members."""

    candidates: np.ndarray  # (g, 3) previous (cx, cy, R) [m]
    members: list[np.ndarray] = field(default_factory=list)  # current indices per group


def _detect_metres(
    xy: np.ndarray,
    theta: np.ndarray,
    params: GroupParams,
    prior: _Prior | None = None,
    theta_slow: np.ndarray | None = None,
) -> tuple[GroupDetection, np.ndarray]:
    """Detection on metric input; returns the detection and its groups' (cx, cy, R) [m]."""
    n = len(xy)
    quantum = _resolve_quantum(params, theta)
    if n == 0:
        empty = GroupDetection([], np.zeros(0, dtype=int), np.zeros(0, dtype=int), 0.0, quantum)
        return empty, np.zeros((0, 3))
    frame = _Frame(xy, theta, params, quantum, theta_slow)
    cands = frame.candidates()
    open_cost = np.full(len(cands), params.group_cost)
    bonus = np.zeros((n, len(cands)))
    if prior is not None:
        kept = [
            (m, frame.fit(m, c)) for m, c in zip(prior.members, prior.candidates) if m.size >= 2
        ]
        if kept:
            cands = np.concatenate([cands, np.array([c for _, c in kept])])
            discounted = params.group_cost * (1.0 - params.keep_discount)
            open_cost = np.concatenate([open_cost, np.full(len(kept), discounted)])
            extra = np.zeros((n, len(kept)))
            for g, (members, _) in enumerate(kept):
                extra[members, g] = params.stick_bonus
            bonus = np.concatenate([bonus, extra], axis=1)
    cost = np.maximum(frame.cost(cands) - bonus, 0.0)
    is_open, energy = _facility_location(cost, open_cost, params.outlier_cost)
    fitted_sets: set[tuple[int, ...]] = set()  # member sets already fitted: no need to refit
    for _ in range(params.max_iterations - 1):
        labels = _assign(cost, is_open, params.outlier_cost)
        fitted = []
        for col in np.flatnonzero(is_open):
            members = np.flatnonzero(labels == col)
            key = tuple(members.tolist())
            if members.size >= 2 and key not in fitted_sets:
                fitted_sets.add(key)
                fitted.append(frame.fit(members, cands[col]))
        if not fitted:
            break
        new = np.array(fitted)
        cands = np.concatenate([cands, new])
        # Fitted candidates are new proposals: full opening cost, no stickiness.
        open_cost = np.concatenate([open_cost, np.full(len(new), params.group_cost)])
        cost = np.concatenate([cost, frame.cost(new)], axis=1)
        start = np.concatenate([is_open, np.zeros(len(new), dtype=bool)])
        is_open_new, energy_new = _facility_location(cost, open_cost, params.outlier_cost, start)
        if energy_new >= energy - 1e-9:
            break
        is_open, energy = is_open_new, energy_new
    labels_col = _assign(cost, is_open, params.outlier_cost)
    groups: list[DetectedGroup] = []
    kept_cands: list[np.ndarray] = []
    labels = np.full(n, -1, dtype=int)
    for col in np.unique(labels_col[labels_col >= 0]):
        members = np.flatnonzero(labels_col == col)
        if members.size < 2:
            continue
        labels[members] = len(groups)
        center = cands[col, :2].copy()
        radius = float(np.mean(np.hypot(*(xy[members] - center).T)))
        groups.append(DetectedGroup(members, center, radius, float(cost[members, col].sum())))
        kept_cands.append(cands[col].copy())
    detection = GroupDetection(groups, np.flatnonzero(labels < 0), labels, energy, quantum)
    return detection, np.array(kept_cands).reshape(-1, 3)


# -- the learned pairwise affinity ---------------------------------------------------------------
PAIR_STRIDES = (0.3, 0.6, 0.9)  # [m] strides of the votes compared between two people
NEIGHBOUR_RADIUS = 1.5  # [m] "near both" radius for the common-neighbours feature
BLOCK_CAP = 2.0  # [m] blocking feature when nobody stands between the two
_BASE_FEATURES = (
    "distance",  # [m] between the two people
    "distance_sq",  # [m^2]
    "facing_error_min",  # [rad] smaller of the two angles between a facing and the other person
    "facing_error_max",  # [rad] the larger one
    "facing_cos_sum",  # cos of both facing errors, summed
    "vote_gap_0.3",  # [m] distance between their GCFF votes at a 0.3 m stride
    "vote_gap_0.6",  # [m] ... 0.6 m stride
    "vote_gap_0.9",  # [m] ... 0.9 m stride
    "vote_gap_min",  # [m] smallest of the three
    "blocker_offset",  # [m] nearest third person's distance from the segment between them
    "quantised",  # 1 when orientations are quantised (lattice found), else 0
    "facing_dot",  # cos of the angle between their facings
    "shared_ospace_error",  # [rad] worse member's facing error at their best shared centre
    "shared_ospace_radius",  # [m] distance of that centre from the first person
    "neighbour_rank",  # 0 when one is the other's nearest neighbour, 1 next nearest, ...
    "common_neighbours",  # people within NEIGHBOUR_RADIUS of both
)
_SLOW_FROM = (2, 3, 4, 5, 6, 7, 8, 11, 12, 13)  # base features recomputed with smoothed facing
FEATURE_NAMES: tuple[str, ...] = (
    _BASE_FEATURES
    + tuple(f"slow_{_BASE_FEATURES[k]}" for k in _SLOW_FROM)
    + ("distance_x_facing_error",)
)
_STRIDE_COLUMN = np.asarray(PAIR_STRIDES)[:, None]  # (3, 1) for broadcasting over pairs

OSPACE_STRIDE_MIN = 0.3  # [m] smallest stride placing a group's o-space centre (as recorded.py)
MEMBER_BLOCK = 0.25  # [m] a third person this close to the segment person -> centre blocks it
MEMBER_FEATURE_NAMES: tuple[str, ...] = (
    "distance",  # [m] person to the group's o-space centre
    "distance_to_ring",  # [m] that distance minus the members' mean distance (the ring radius)
    "abs_distance_to_ring",  # [m] its magnitude
    "facing_error",  # [rad] facing vs the direction to the centre, beyond the dead zone
    "slow_facing_error",  # [rad] the same with the smoothed facing
    "facing_error_min",  # [rad] the smaller of the two
    "facing_error_x_distance",  # [rad m]
    "pair_logit_mean",  # mean pair logit to the group's (other) members
    "pair_logit_min",  # the weakest of those pair logits
    "pair_logit_max",  # the strongest
    "n_other_members",  # members other than this person
    "distance_rank",  # 0 for the person nearest the centre, 1 next, ...
    "blocker_offset",  # [m] nearest person between this one and the centre (nearer the centre)
    "blocked",  # 1 when that person stands within MEMBER_BLOCK of the segment
)
MEMBER_ITERATIONS = 3  # alternations of o-space centres and learned membership


def _facing_pair_part(
    facing: np.ndarray, dead: float, i: np.ndarray, j: np.ndarray, d: np.ndarray, dist: np.ndarray
) -> np.ndarray:
    """The facing-dependent pair features, ``(10, P)`` in the order of ``_SLOW_FROM``.

    ``d = xy[j] - xy[i]`` and ``dist = |d|``. The shared o-space candidates of a pair are its
    mean votes at ``PAIR_STRIDES`` and its midpoint; from person i the mean vote at stride s
    lies along ``d + s (f_i + f_j)``, from person j along ``-d + s (f_i + f_j)``, and the
    midpoint along ``d`` and ``-d`` (so its facing errors are the pair's own).
    """
    fix, fiy = facing[i, 0], facing[i, 1]
    fjx, fjy = facing[j, 0], facing[j, 1]
    dx, dy = d[:, 0], d[:, 1]
    safe = np.maximum(dist, 1e-9)
    sx, sy = fix + fjx, fiy + fjy  # f_i + f_j
    # Vectors from i (rows 0-2) and from j (rows 3-5) to their mean votes at each stride.
    vx = np.concatenate([dx + _STRIDE_COLUMN * sx, -dx + _STRIDE_COLUMN * sx])
    vy = np.concatenate([dy + _STRIDE_COLUMN * sy, -dy + _STRIDE_COLUMN * sy])
    vn = np.hypot(vx, vy)
    fx = np.concatenate([np.broadcast_to(fix, (3, len(i))), np.broadcast_to(fjx, (3, len(i)))])
    fy = np.concatenate([np.broadcast_to(fiy, (3, len(i))), np.broadcast_to(fjy, (3, len(i)))])
    cos = np.empty((8, len(i)))
    cos[0] = (dx * fix + dy * fiy) / safe
    cos[1] = -(dx * fjx + dy * fjy) / safe
    cos[2:] = (vx * fx + vy * fy) / np.maximum(vn, 1e-9)
    err = np.maximum(np.arccos(np.minimum(np.maximum(cos, -1.0), 1.0)) - dead, 0.0)
    err_i, err_j = err[0], err[1]
    # Candidates in the reference order: mean vote 0.3, midpoint, mean vote 0.6, 0.9.
    worse = np.maximum(err[2:5], err[5:8])
    mid = np.maximum(err_i, err_j)
    cand_err = np.stack([worse[0], mid, worse[1], worse[2]])
    cand_rad = np.stack([0.5 * vn[0], 0.5 * dist, 0.5 * vn[1], 0.5 * vn[2]])
    pick = np.argmin(cand_err, axis=0)
    cols = np.arange(len(i))
    gaps = np.hypot(_STRIDE_COLUMN * (fix - fjx) - dx, _STRIDE_COLUMN * (fiy - fjy) - dy)
    out = np.empty((10, len(i)))
    out[0] = np.minimum(err_i, err_j)
    out[1] = mid
    out[2] = np.cos(err_i) + np.cos(err_j)
    out[3:6] = gaps
    out[6] = gaps.min(axis=0)
    out[7] = fix * fjx + fiy * fjy
    out[8] = cand_err[pick, cols]
    out[9] = cand_rad[pick, cols]
    return out


def pair_features(
    xy: np.ndarray, theta: np.ndarray, quantum: float, theta_slow: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features of every pair of people, ``(i, j, F)`` with ``i < j`` and ``F`` (P, k).

    ``xy`` in metres, ``theta`` and ``theta_slow`` (a tracker's smoothed facing; the current
    facing when None) in radians; facing errors are measured beyond half the orientation
    ``quantum``. Columns are :data:`FEATURE_NAMES`: distances, GCFF vote agreement at three
    strides, whether a third person stands between them (visibility), their best shared
    o-space, and the neighbourhood.
    """
    n = len(xy)
    i, j = np.triu_indices(n, 1)
    if len(i) == 0:
        return i, j, np.zeros((0, len(FEATURE_NAMES)))
    dead = quantum / 2.0
    d = xy[j] - xy[i]
    delta = xy[None, :, :] - xy[:, None, :]  # (a, b, 2): a -> b
    near = np.hypot(delta[..., 0], delta[..., 1])
    dist = near[i, j]
    facing = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    now = _facing_pair_part(facing, dead, i, j, d, dist)
    if theta_slow is None:
        slow = now
    else:
        slow_facing = np.stack([np.cos(theta_slow), np.sin(theta_slow)], axis=1)
        slow = _facing_pair_part(slow_facing, dead, i, j, d, dist)
    # Third people between the two: distance from the segment, for those strictly along it.
    w = delta[i]  # (P, n, 2): i -> everyone
    dx, dy = d[:, 0:1], d[:, 1:2]
    along = (w[..., 0] * dx + w[..., 1] * dy) / np.maximum(dist * dist, 1e-9)[:, None]
    offset = np.abs(dx * w[..., 1] - dy * w[..., 0]) / np.maximum(dist, 1e-9)[:, None]
    between = (along > 0.0) & (along < 1.0)
    rows = np.arange(len(i))
    between[rows, i] = False
    between[rows, j] = False
    blocker = np.min(np.where(between, offset, BLOCK_CAP), axis=1)
    np.fill_diagonal(near, np.inf)
    rank = np.argsort(np.argsort(near, axis=1), axis=1)
    close = (near < NEIGHBOUR_RADIUS).astype(float)
    common = (close @ close.T)[i, j]
    features = np.empty((len(i), len(FEATURE_NAMES)))
    features[:, 0] = dist
    features[:, 1] = dist * dist
    features[:, 2:9] = now[0:7].T
    features[:, 9] = blocker
    features[:, 10] = float(dead > 0.0)
    features[:, 11:14] = now[7:10].T
    features[:, 14] = np.minimum(rank[i, j], rank[j, i])
    features[:, 15] = common
    features[:, 16:26] = slow.T
    features[:, 26] = dist * (now[0] + now[1])
    return i, j, features


@dataclass(frozen=True)
class AffinityModel:
    """A learned model of F-formations, with its provenance.

    Two logistic regressions on standardised features. The *pair* model:
    ``logit = coef . (pair_features - mean) / scale + intercept``, "these two people share
    an F-formation". The *membership* model: ``member_coef . (member_features -
    member_mean) / member_scale + member_intercept``, "this person belongs to the group whose
    o-space centre and members are these". Detection clusters the pair logits shifted by
    ``bias``, then alternates o-space centres and membership (a person joins the group with
    the best membership logit when it exceeds ``member_threshold``). ``memory`` is the weight
    of the previous frame's pair logit in the tracker's moving average, ``facing_memory`` that
    of the previous smoothed facing. ``bias``, ``memory`` and ``member_threshold`` are chosen
    on the fitting frames; ``tuned_on`` names those frames, ``auxiliary`` the frames of other
    datasets the two regressions also learned from (weighted down; never the reported ones).
    """

    mean: tuple[float, ...]
    scale: tuple[float, ...]
    coef: tuple[float, ...]
    intercept: float
    member_mean: tuple[float, ...]
    member_scale: tuple[float, ...]
    member_coef: tuple[float, ...]
    member_intercept: float
    bias: float = 0.0
    memory: float = 0.0
    member_threshold: float = 0.0
    facing_memory: float = 0.5
    tuned_on: tuple[str, ...] = ()
    auxiliary: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for names, prefix in ((FEATURE_NAMES, ""), (MEMBER_FEATURE_NAMES, "member_")):
            lengths = [len(getattr(self, prefix + key)) for key in ("mean", "scale", "coef")]
            if any(length != len(names) for length in lengths):
                raise ValueError(
                    f"an AffinityModel needs {len(names)} {prefix}means, scales and "
                    f"coefficients (one per {prefix.upper()}FEATURE_NAMES entry), got "
                    f"{', '.join(map(str, lengths))}"
                )
            if not all(s > 0 for s in getattr(self, prefix + "scale")):
                raise ValueError(f"AffinityModel.{prefix}scale values must be > 0")
        if not (0.0 <= self.memory < 1.0 and 0.0 <= self.facing_memory < 1.0):
            raise ValueError("AffinityModel.memory and facing_memory must be in [0, 1)")
        # Raw-feature weights (standardisation folded in): one dot product per evaluation.
        pair_w = np.asarray(self.coef) / np.asarray(self.scale)
        member_w = np.asarray(self.member_coef) / np.asarray(self.member_scale)
        object.__setattr__(self, "_pair_w", pair_w)
        object.__setattr__(self, "_pair_b", float(self.intercept - np.asarray(self.mean) @ pair_w))
        object.__setattr__(self, "_member_w", member_w)
        object.__setattr__(
            self,
            "_member_b",
            float(self.member_intercept - np.asarray(self.member_mean) @ member_w),
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AffinityModel:
        """From the plain dict stored in :data:`AFFINITY` (lists become tuples)."""
        fields = dict(data)
        for key in ("mean", "scale", "coef", "member_mean", "member_scale", "member_coef"):
            fields[key] = tuple(fields.get(key, ()))
        fields["tuned_on"] = tuple(fields.get("tuned_on", ()))
        fields["auxiliary"] = tuple(fields.get("auxiliary", ()))
        fields.pop("objective", None)
        return cls(**fields)

    def as_dict(self) -> dict[str, Any]:
        """The plain dict :meth:`from_dict` reads (what ``AFFINITY`` stores)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    def logits(self, features: np.ndarray) -> np.ndarray:
        """Pair logits (without ``bias``) of pair features ``(P, k)``."""
        return features @ self._pair_w + self._pair_b  # type: ignore[attr-defined]

    def member_logits(self, features: np.ndarray) -> np.ndarray:
        """Membership logits of member features ``(..., k)``."""
        return features @ self._member_w + self._member_b  # type: ignore[attr-defined]


def correlation_clustering(n: int, i: np.ndarray, j: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Labels maximising the summed weight of pairs put together (weights may be negative).

    Starts from singletons and applies the best single move (a person to another cluster or
    alone) or merge of two clusters while one gains. No move or merge that joins people
    across two components of the graph of positive weights ever gains, so each component is
    searched on its own: a pair is joined outright, larger components by the greedy search.
    """
    labels = np.arange(n)
    positive = np.flatnonzero(w > 0.0)
    if positive.size == 0:
        return labels
    root = list(range(n))

    def find(a: int) -> int:
        while root[a] != a:
            root[a] = root[root[a]]
            a = root[a]
        return a

    pair_weight: dict[tuple[int, int], float] = {}
    for a, b, value in zip(i[positive].tolist(), j[positive].tolist(), w[positive].tolist()):
        pair_weight[(a, b) if a < b else (b, a)] = value
        ra, rb = find(a), find(b)
        if ra != rb:
            root[max(ra, rb)] = min(ra, rb)
    components: dict[int, list[int]] = {}
    for a in range(n):
        components.setdefault(find(a), []).append(a)
    weights: np.ndarray | None = None
    for members in components.values():
        if len(members) == 1:
            continue
        if len(members) == 2:
            # Two singletons joined by a positive weight: the search merges them if it gains.
            if pair_weight[(members[0], members[1])] > 1e-9:
                labels[members[1]] = members[0]
            continue
        if weights is None:
            weights = np.zeros((n, n))
            weights[i, j] = w
            weights[j, i] = w
        sub = _greedy_clustering(weights[np.ix_(members, members)].tolist())
        for local, a in enumerate(members):
            labels[a] = members[sub[local]]
    return labels


def _greedy_clustering(weights: list[list[float]]) -> list[int]:
    """The greedy correlation clustering of one component (``weights``: m x m, zero diagonal).

    Labels are local indices. Each step takes the best gain among moving one person to
    another cluster, leaving to be alone, and merging two clusters (merges only when strictly
    better than the best move), scanning in index order as the vectorised search did.
    """
    m = len(weights)
    labels = list(range(m))
    # pull[p][c]: summed weight from p to the members of cluster c.
    pull = [row[:] for row in weights]
    sizes = [1] * m
    for _ in range(4 * m * m + 10):
        best_gain, move = -math.inf, (0, 0, 0)
        empty = next((c for c in range(m) if sizes[c] == 0), -1)
        for p in range(m):
            row = pull[p]
            own_label = labels[p]
            own = row[own_label]
            for c in range(m):
                if c == own_label:
                    continue
                if sizes[c]:
                    gain = row[c] - own
                elif c == empty:
                    gain = -own
                else:
                    continue
                if gain > best_gain:
                    best_gain, move = gain, (0, p, c)
        used = [c for c in range(m) if sizes[c]]
        if len(used) > 1:
            best_merge, pair = -math.inf, (0, 0)
            for a in used:
                members_a = [p for p in range(m) if labels[p] == a]
                for b in used:
                    if b == a:
                        continue
                    between = 0.0
                    for p in members_a:
                        between += pull[p][b]
                    if between > best_merge:
                        best_merge, pair = between, (a, b)
            if best_merge > best_gain:
                best_gain, move = best_merge, (1, pair[0], pair[1])
        if best_gain <= 1e-9:
            break
        kind, x, target = move
        movers = [x] if kind == 0 else [p for p in range(m) if labels[p] == target]
        dest = target if kind == 0 else x
        for p in movers:
            source = labels[p]
            labels[p] = dest
            sizes[source] -= 1
            sizes[dest] += 1
            for q in range(m):
                w_qp = weights[q][p]
                pull[q][source] -= w_qp
                pull[q][dest] += w_qp
    return labels


def ospace_centers(
    xy: np.ndarray, facing: np.ndarray, member_mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """O-space centres ``(G, 2)`` [m] of groups given as a ``(G, n)`` member mask, and the
    members' mean distance to them ``(G,)``.

    A group's centre is the mean of its members' votes (GCFF's rule), each a stride in front
    of its member; the stride is the members' mean distance to their centroid (at least
    ``OSPACE_STRIDE_MIN``), the rule :func:`fjoin_env.recorded.ospace_center` uses for the
    recorded ground truth: inward-facing rings give their centroid, side-by-side pairs a
    point in front of them.
    """
    mask = member_mask.astype(float)
    size = mask.sum(axis=1)
    centroid = (mask @ xy) / size[:, None]
    to_centroid = np.hypot(xy[None, :, 0] - centroid[:, 0:1], xy[None, :, 1] - centroid[:, 1:2])
    stride = np.maximum((to_centroid * mask).sum(axis=1) / size, OSPACE_STRIDE_MIN)
    centers = centroid + stride[:, None] * (mask @ facing) / size[:, None]
    return centers, stride


def member_features(
    xy: np.ndarray,
    facing: np.ndarray,
    facing_slow: np.ndarray,
    dead: float,
    centers: np.ndarray,
    member_mask: np.ndarray,
    logits: np.ndarray,
) -> np.ndarray:
    """Everyone's features for membership in each group, ``(G, n, k)``
    (:data:`MEMBER_FEATURE_NAMES`).

    ``centers`` (G, 2) [m] and ``member_mask`` (G, n) describe the groups, ``logits`` (n, n)
    the pair logits (any diagonal), ``dead`` [rad] the facing error that costs nothing.
    """
    g_count, n = member_mask.shape
    vx = centers[:, 0:1] - xy[None, :, 0]  # (G, n) person -> centre
    vy = centers[:, 1:2] - xy[None, :, 1]
    r = np.hypot(vx, vy)
    safe = np.maximum(r, 1e-9)
    cos = np.empty((2, g_count, n))
    cos[0] = (vx * facing[:, 0] + vy * facing[:, 1]) / safe
    cos[1] = (vx * facing_slow[:, 0] + vy * facing_slow[:, 1]) / safe
    err = np.maximum(np.arccos(np.minimum(np.maximum(cos, -1.0), 1.0)) - dead, 0.0)
    mask = member_mask.astype(float)
    size = mask.sum(axis=1, keepdims=True)
    ring = (r * mask).sum(axis=1, keepdims=True) / size
    # Pair logits from each person to the group's other members.
    others = np.broadcast_to(member_mask[:, None, :], (g_count, n, n)).copy()
    idx = np.arange(n)
    others[:, idx, idx] = False
    to_members = np.broadcast_to(logits[None, :, :], (g_count, n, n))
    count = others.sum(axis=2)
    total = np.where(others, to_members, 0.0).sum(axis=2)
    low = np.where(others, to_members, np.inf).min(axis=2)
    high = np.where(others, to_members, -np.inf).max(axis=2)
    rank = np.argsort(np.argsort(r, axis=1), axis=1)
    # Visibility: person k between person a and the centre, nearer the centre than a.
    wx = xy[None, :, 0] - xy[:, None, 0]  # (a, k) a -> k
    wy = xy[None, :, 1] - xy[:, None, 1]
    along = (vx[:, :, None] * wx[None] + vy[:, :, None] * wy[None]) / np.maximum(r * r, 1e-9)[
        :, :, None
    ]
    offset = np.abs(vx[:, :, None] * wy[None] - vy[:, :, None] * wx[None]) / safe[:, :, None]
    between = (along > 0.0) & (along < 1.0) & (r[:, None, :] < r[:, :, None])
    between[:, idx, idx] = False
    blocker = np.min(np.where(between, offset, BLOCK_CAP), axis=2)
    out = np.empty((g_count, n, len(MEMBER_FEATURE_NAMES)))
    out[..., 0] = r
    out[..., 1] = r - ring
    out[..., 2] = np.abs(r - ring)
    out[..., 3] = err[0]
    out[..., 4] = err[1]
    out[..., 5] = np.minimum(err[0], err[1])
    out[..., 6] = err[0] * r
    out[..., 7] = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    out[..., 8] = np.where(count > 0, low, 0.0)
    out[..., 9] = np.where(count > 0, high, 0.0)
    out[..., 10] = count
    out[..., 11] = rank
    out[..., 12] = blocker
    out[..., 13] = blocker < MEMBER_BLOCK
    return out


def _affinity_groups(
    xy: np.ndarray,
    facing: np.ndarray,
    facing_slow: np.ndarray,
    dead: float,
    i: np.ndarray,
    j: np.ndarray,
    w: np.ndarray,
    model: AffinityModel,
    bias: float,
    threshold: float,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Groups from pair logits ``w`` (smoothed, without bias): their members (sorted index
    arrays, ordered by first member), o-space centres ``(G, 2)`` and mean radii ``(G,)``.

    The correlation clustering of ``w + bias`` proposes groups; then, as GCFF alternates
    labelling and centres, each group's o-space centre is placed and everyone joins the group
    whose learned membership logit is best, when it exceeds ``threshold`` (else no group),
    until the groups stop changing (at most ``MEMBER_ITERATIONS`` times); last, groups merge
    while a union explains its members better (:func:`_merge_groups`).
    """
    n = len(xy)
    clusters = correlation_clustering(n, i, j, w + bias)
    counts = np.bincount(clusters, minlength=n)
    sizable = np.flatnonzero(counts >= 2)  # labels of clusters of two or more
    if len(sizable) == 0:
        return [], np.zeros((0, 2)), np.zeros(0)
    mask = clusters[None, :] == sizable[:, None]  # (G, n)
    mask = mask[np.argsort(np.argmax(mask, axis=1), kind="stable")]  # by first member
    logits = np.zeros((n, n))
    logits[i, j] = w
    logits[j, i] = w
    centers, _ = ospace_centers(xy, facing, mask)
    for _ in range(MEMBER_ITERATIONS):
        scores = model.member_logits(
            member_features(xy, facing, facing_slow, dead, centers, mask, logits)
        )
        best = np.argmax(scores, axis=0)
        joined = scores[best, np.arange(n)] > threshold
        new = (best[None, :] == np.arange(len(mask))[:, None]) & joined[None, :]
        new = new[new.sum(axis=1) >= 2]
        if new.shape == mask.shape and np.array_equal(new, mask):
            break
        mask = new
        if len(mask) == 0:
            return [], np.zeros((0, 2)), np.zeros(0)
        order = np.argsort(np.argmax(mask, axis=1), kind="stable")
        mask = mask[order]
        centers, _ = ospace_centers(xy, facing, mask)
    mask, centers = _merge_groups(
        xy, facing, facing_slow, dead, mask, centers, logits, model, threshold
    )
    radii = (
        np.hypot(xy[None, :, 0] - centers[:, 0:1], xy[None, :, 1] - centers[:, 1:2]) * mask
    ).sum(axis=1) / mask.sum(axis=1)
    return [np.flatnonzero(row) for row in mask], centers, radii


def _merge_groups(
    xy: np.ndarray,
    facing: np.ndarray,
    facing_slow: np.ndarray,
    dead: float,
    mask: np.ndarray,
    centers: np.ndarray,
    logits: np.ndarray,
    model: AffinityModel,
    threshold: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Merge groups while a union explains its members better than its two parts.

    GCFF's label cost prefers one o-space to two when the votes allow it; here the learned
    membership decides: two groups merge when every member of the union clears ``threshold``
    at the union's o-space centre and the members' summed membership logits exceed those of
    the two groups apart (the best such merge first). A wide ring whose opposite members are
    too far apart for their pair evidence to agree is found whole this way.
    """
    while len(mask) >= 2:
        own = model.member_logits(
            member_features(xy, facing, facing_slow, dead, centers, mask, logits)
        )
        own_sum = (own * mask).sum(axis=1)
        a, b = np.triu_indices(len(mask), 1)
        union = mask[a] | mask[b]
        union_centers, _ = ospace_centers(xy, facing, union)
        scores = model.member_logits(
            member_features(xy, facing, facing_slow, dead, union_centers, union, logits)
        )
        clears = np.all(scores > threshold, axis=1, where=union)
        gain = np.where(clears, (scores * union).sum(axis=1) - own_sum[a] - own_sum[b], -np.inf)
        k = int(np.argmax(gain))
        if not gain[k] > 0.0:
            break
        keep = np.ones(len(mask), dtype=bool)
        keep[[a[k], b[k]]] = False
        mask = np.concatenate([mask[keep], union[k : k + 1]])
        mask = mask[np.argsort(np.argmax(mask, axis=1), kind="stable")]
        centers, _ = ospace_centers(xy, facing, mask)
    return mask, centers


def _detect_affinity(
    xy: np.ndarray,
    theta: np.ndarray,
    model: AffinityModel,
    params: GroupParams,
    theta_slow: np.ndarray | None = None,
    previous_logits: np.ndarray | None = None,
) -> tuple[GroupDetection, np.ndarray]:
    """Affinity detection on metric input; returns the detection and its pair logits (n, n)
    (smoothed, without bias; NaN on the diagonal).

    ``previous_logits`` (n, n), NaN where unknown, are last frame's logits of the same people.
    """
    n = len(xy)
    quantum = _resolve_quantum(params, theta)
    if n < 2:
        labels = np.full(n, -1, dtype=int)
        return GroupDetection([], np.arange(n), labels, 0.0, quantum), np.full((n, n), np.nan)
    i, j, features = pair_features(xy, theta, quantum, theta_slow)
    w = model.logits(features)
    if previous_logits is not None and model.memory > 0:
        before = previous_logits[i, j]
        known = np.isfinite(before)
        w = np.where(known, model.memory * before + (1.0 - model.memory) * w, w)
    facing = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    facing_slow = (
        facing if theta_slow is None else np.stack([np.cos(theta_slow), np.sin(theta_slow)], 1)
    )
    members, centers, radii = _affinity_groups(
        xy, facing, facing_slow, quantum / 2.0, i, j, w, model, model.bias, model.member_threshold
    )
    logits = np.full((n, n), np.nan)
    logits[i, j] = w
    logits[j, i] = w
    labels = np.full(n, -1, dtype=int)
    groups: list[DetectedGroup] = []
    energy = 0.0
    for k, m in enumerate(members):
        labels[m] = k
        inside = logits[np.ix_(m, m)][np.triu_indices(len(m), 1)] + model.bias
        energy -= float(inside.sum())
        groups.append(DetectedGroup(m, centers[k].copy(), float(radii[k]), -float(inside.sum())))
    detection = GroupDetection(groups, np.flatnonzero(labels < 0), labels, energy, quantum)
    return detection, logits


def _as_people(x: np.ndarray, y: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, theta = (np.asarray(a, dtype=float).ravel() for a in (x, y, theta))
    if not len(x) == len(y) == len(theta):
        raise ValueError(
            f"x, y, theta must have equal lengths, got {len(x)}, {len(y)}, {len(theta)}"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(theta))):
        raise ValueError("x, y and theta must be finite")
    return np.stack([x, y], axis=1), theta


def _to_input_units(detection: GroupDetection, metres_per_unit: float) -> GroupDetection:
    for g in detection.groups:
        g.center = g.center / metres_per_unit
        g.radius = g.radius / metres_per_unit
    return detection


METHODS: tuple[str, ...] = ("affinity", "votes")


def default_affinity() -> AffinityModel:
    """The affinity model fitted on all three released recorded datasets (see docs)."""
    global _DEFAULT_AFFINITY
    if _DEFAULT_AFFINITY is None:
        entry = AFFINITY.get("default")
        if not entry:
            raise RuntimeError("no default affinity model is stored in perception.groups.AFFINITY")
        _DEFAULT_AFFINITY = AffinityModel.from_dict(entry)
    return _DEFAULT_AFFINITY


_DEFAULT_AFFINITY: AffinityModel | None = None  # parsed once: detect() runs every frame


def _check_method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"unknown group detection method {method!r}; known: {', '.join(METHODS)}")
    return method


def detect(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    params: GroupParams | None = None,
    metres_per_unit: float = 1.0,
    method: str = "affinity",
    affinity: AffinityModel | None = None,
) -> GroupDetection:
    """Find every F-formation in one frame.

    ``x, y`` are ground positions in units of ``metres_per_unit`` metres (1.0: metres, 0.01:
    centimetres), ``theta`` facing directions [rad]. ``method`` is ``"affinity"`` (the learned
    pairwise model, :func:`default_affinity` unless ``affinity`` is given; ``params`` then
    only shape the o-space centre fit) or ``"votes"`` (the facility-location vote model with
    ``params``). Centres come back in the input's units.
    """
    if not metres_per_unit > 0:
        raise ValueError(f"metres_per_unit must be > 0, got {metres_per_unit}")
    _check_method(method)
    xy, theta = _as_people(x, y, theta)
    xy = xy * metres_per_unit
    params = params or GroupParams()
    if method == "votes":
        detection, _ = _detect_metres(xy, theta, params)
    else:
        detection, _ = _detect_affinity(xy, theta, affinity or default_affinity(), params)
    return _to_input_units(detection, metres_per_unit)


class PersonFollower:
    """Follows people from frame to frame and keeps a smoothed facing for each.

    People are matched by ``ids`` when given, else by nearest position (an optimal
    assignment); a match farther than ``match_gate`` [m] is a new person. The smoothed facing
    is an exponential moving average of unit facing vectors with weight ``facing_memory`` on
    the past. :class:`GroupTracker` uses it; training uses it to see what the tracker sees.
    """

    def __init__(self, facing_memory: float, match_gate: float) -> None:
        if not 0.0 <= facing_memory < 1.0 or not match_gate > 0:
            raise ValueError("facing_memory must be in [0, 1) and match_gate > 0")
        self.facing_memory = float(facing_memory)
        self.match_gate = float(match_gate)
        self.reset()

    def reset(self) -> None:
        self._ids: np.ndarray | None = None
        self._xy = np.zeros((0, 2))
        self._slow = np.zeros((0, 2))
        self.n_frames = 0

    def step(
        self, xy: np.ndarray, theta: np.ndarray, ids: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(mapping, theta_slow)``: each previous person's index now (-1: gone or new), and
        everyone's smoothed facing [rad]. ``xy`` in metres."""
        mapping = self._associate(xy, ids) if self.n_frames else np.zeros(0, dtype=int)
        found = np.flatnonzero(mapping >= 0)
        jumped = np.hypot(*(xy[mapping[found]] - self._xy[found]).T) > self.match_gate
        mapping[found[jumped]] = -1
        now = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        slow = now.copy()
        prev = np.flatnonzero(mapping >= 0)
        cur = mapping[prev]
        slow[cur] = self.facing_memory * self._slow[prev] + (1.0 - self.facing_memory) * now[cur]
        norm = np.hypot(slow[:, 0], slow[:, 1])
        # Opposite facings can cancel: fall back to the current facing then.
        slow = np.where((norm > 1e-6)[:, None], slow / np.maximum(norm, 1e-6)[:, None], now)
        self._ids = None if ids is None else np.asarray(ids).copy()
        self._xy = xy.copy()
        self._slow = slow
        self.n_frames += 1
        return mapping, np.arctan2(slow[:, 1], slow[:, 0])

    def _associate(self, xy: np.ndarray, ids: np.ndarray | None) -> np.ndarray:
        n_prev = len(self._xy)
        mapping = np.full(n_prev, -1, dtype=int)
        if ids is not None and self._ids is not None:
            where = {v: k for k, v in enumerate(np.asarray(ids).tolist())}
            for k, pid in enumerate(self._ids.tolist()):
                mapping[k] = where.get(pid, -1)
            return mapping
        if n_prev == 0 or len(xy) == 0:
            return mapping
        d = np.hypot(*(self._xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        rows, cols = linear_sum_assignment(d)
        ok = d[rows, cols] <= self.match_gate
        mapping[rows[ok]] = cols[ok]
        return mapping


class GroupTracker:
    """Streaming detection with temporal smoothing over consecutive frames.

    ``update`` takes one frame's people and returns its :class:`GroupDetection`. With the
    ``"affinity"`` method each pair's logit is a moving average over frames
    (``AffinityModel.memory``) and the pair features also use each person's smoothed facing
    (``AffinityModel.facing_memory``); with ``"votes"`` last frame's groups are cheaper to keep
    (``GroupParams.keep_discount``, ``stick_bonus``, ``facing_memory``). People are followed
    by :class:`PersonFollower` (by id, or by position without ids; anyone who moved farther
    than ``GroupParams.match_gate`` starts afresh). ``reset`` forgets everything.
    """

    def __init__(
        self,
        params: GroupParams | None = None,
        metres_per_unit: float = 1.0,
        method: str = "affinity",
        affinity: AffinityModel | None = None,
    ) -> None:
        if not metres_per_unit > 0:
            raise ValueError(f"metres_per_unit must be > 0, got {metres_per_unit}")
        self.method = _check_method(method)
        self.params = params or GroupParams()
        self.affinity = (affinity or default_affinity()) if method == "affinity" else None
        self.metres_per_unit = float(metres_per_unit)
        memory = (
            self.affinity.facing_memory if self.affinity is not None else self.params.facing_memory
        )
        self.follower = PersonFollower(memory, self.params.match_gate)
        self.reset()

    @property
    def n_frames(self) -> int:
        return self.follower.n_frames

    def reset(self) -> None:
        """Forget previous frames."""
        self.follower.reset()
        self._prev_groups: list[np.ndarray] = []  # previous-frame indices per group
        self._prev_cands = np.zeros((0, 3))
        self._prev_logits = np.zeros((0, 0))

    def update(
        self,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray,
        ids: np.ndarray | None = None,
    ) -> GroupDetection:
        """Detect the groups of the next frame, smoothed by the previous ones."""
        xy, theta = _as_people(x, y, theta)
        xy = xy * self.metres_per_unit
        if ids is not None:
            ids = np.asarray(ids).ravel()
            if len(ids) != len(xy):
                raise ValueError(f"{len(ids)} ids for {len(xy)} people")
            if len(set(ids.tolist())) != len(ids):
                raise ValueError("ids must be unique within a frame")
        mapping, theta_slow = self.follower.step(xy, theta, ids)
        if self.follower.facing_memory == 0:
            theta_slow = None
        if self.affinity is not None:
            previous = np.full((len(xy), len(xy)), np.nan)
            prev_k = np.flatnonzero(mapping >= 0)
            cur_k = mapping[prev_k]
            previous[np.ix_(cur_k, cur_k)] = self._prev_logits[np.ix_(prev_k, prev_k)]
            detection, self._prev_logits = _detect_affinity(
                xy, theta, self.affinity, self.params, theta_slow, previous
            )
        else:
            detection, self._prev_cands = _detect_metres(
                xy, theta, self.params, self._prior(mapping), theta_slow
            )
        self._prev_groups = [g.members.copy() for g in detection.groups]
        return _to_input_units(detection, self.metres_per_unit)

    def _prior(self, mapping: np.ndarray) -> _Prior | None:
        if not self._prev_groups:
            return None
        members = []
        for g in self._prev_groups:
            now = mapping[g]  # previous index -> current index or -1
            members.append(np.sort(now[now >= 0]))
        return _Prior(candidates=self._prev_cands, members=members)


def _fitted(name: str) -> dict[str, Any]:
    """Fitted settings stored beside the other models (``perception/models``), plain JSON."""
    path = Path(__file__).resolve().parent / "models" / name
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        message = f"cannot read the group detector's fitted settings {path}: {exc}"
        raise RuntimeError(message) from None


# Vote-model settings tuned with their provenance by ``fjoin groups-eval --method votes --tune``
# (docs/groups.md). "cv": per dataset, tuned on one half of its frames ("first" / "second"),
# used only to report the other half.
VOTES_TUNED: dict[str, Any] = _fitted("group_votes.json")


# Affinity models fitted with their provenance by ``fjoin groups-eval --tune`` (docs/groups.md).
# "cv": per dataset and fold, fitted on that half of its frames, used only to report the other
# half; "lodo": fitted on the other two datasets; "default": fitted on all three.
AFFINITY: dict[str, Any] = _fitted("group_affinity.json")
