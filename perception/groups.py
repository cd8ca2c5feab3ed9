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
    GCFF's alternation of labelling and o-space centres, with learned costs. A pair model
    (logistic regression over GCFF's evidence made robust: the two people's votes compared at
    three strides, their facing errors beyond half the orientation quantum, whether a third
    person stands between them, their best shared o-space, their neighbourhood, each also
    with a smoothed facing) gives "these two share an F-formation" logits; their exact
    correlation clustering proposes groups. Then each group's o-space centre is placed (the
    mean of its members' votes) and everyone joins the group whose learned *membership*
    logit is best (distance and facing to the centre, ring radius, pair logits to the
    members, visibility), until nothing changes; groups merge while a union explains its
    members better (GCFF's label cost, learned). The tracker averages pair logits over frames.
    The weights are *fitted* on recorded, annotated groups (:data:`AFFINITY` stores them
    with the frames they saw).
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
from typing import Any, ClassVar, Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

QUANTA = (math.pi / 2.0, math.pi / 4.0)  # [rad] lattices an "auto" orientation_quantum checks
_QUANTUM_TOL = 1e-6  # [rad]
_QUANTA_FINEST_FIRST = tuple(sorted(QUANTA))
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

    def with_updates(self, **changes: Any) -> GroupParams:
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

    Needs at least two angles: one angle on a lattice proves nothing. Each coarser lattice
    lies on the finer ones, so they are tried finest first and most continuous angles fail
    at once.
    """
    theta = np.asarray(theta, dtype=float)
    if theta.size < 2:
        return 0.0
    if theta.size <= _QUANTUM_SCALAR_MAX:
        try:
            return _scalar_quantum(theta.ravel().tolist())
        except (ValueError, OverflowError):  # NaN or inf: round() refuses, numpy decides
            pass
    found = 0.0
    for q in _QUANTA_FINEST_FIRST:
        steps = theta / q
        if not _maximum(np.abs(steps - np.rint(steps)), axis=None) * q < _QUANTUM_TOL:
            break
        found = q
    return found


_QUANTUM_SCALAR_MAX = 32  # up to this many angles Python floats are cheaper than numpy calls


def _scalar_quantum(angles: list[float]) -> float:
    """:func:`orientation_quantum` of finite angles in Python floats: the same IEEE
    operations (``round`` rounds half to even as ``np.rint`` does; scaling by ``q > 0``
    keeps the maximum the maximum), stopping at the first angle off a lattice."""
    found = 0.0
    for q in _QUANTA_FINEST_FIRST:
        for angle in angles:
            step = angle / q
            if not abs(step - round(step)) * q < _QUANTUM_TOL:
                return found
        found = q
    return found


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
        for j in np.flatnonzero(is_open).tolist():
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
# Everything below runs on every frame the Perceiver sees (a budget of well under a
# millisecond for up to ten people), so it is written as few numpy operations on small arrays:
# positions and facings as complex numbers (a facing error is the angle of one complex
# product), per-size index tables built once, and no Python loop over pairs or people.
# tests/test_groups.py holds a plain per-pair / per-person reference and checks that this
# code gives the same features and groups on every recorded frame and on simulated scenes.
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
    "common_neighbours",  # people within NEIGHBOUR_RADIUS of both
)
_SLOW_FROM = (2, 3, 4, 5, 6, 7, 8, 11, 12, 13)  # base features recomputed with smoothed facing
FEATURE_NAMES: tuple[str, ...] = (
    _BASE_FEATURES
    + tuple(f"slow_{_BASE_FEATURES[k]}" for k in _SLOW_FROM)
    + ("distance_x_facing_error",)
)
_STRIDES = np.asarray(PAIR_STRIDES)[:, None]  # (3, 1) for broadcasting over pairs

OSPACE_STRIDE_MIN = 0.3  # [m] smallest stride placing a group's o-space centre (as recorded.py)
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
    "n_other_members",  # members other than this person
    "blocker_offset",  # [m] nearest person between this one and the centre (nearer the centre)
)
MEMBER_ITERATIONS = 3  # alternations of o-space centres and learned membership
EXACT_CLUSTERING_MAX = 8  # components up to this size are clustered exactly, larger greedily
_TIE = 1e-9  # [m] distances closer than this are equal (ranks, "nearer"): float noise decides
# nothing, so symmetric layouts give the same features however they are computed


@dataclass(frozen=True)
class _Pairs:
    """Index tables for ``n`` people, built once per ``n``."""

    i: np.ndarray  # (P,) first person of each pair (np.triu_indices order)
    j: np.ndarray  # (P,) second person
    rows: np.ndarray  # (P,) arange
    flat: np.ndarray  # (P,) flat index of (i, j) in an (n, n) array
    index: np.ndarray  # (n, n) pair index of (a, b) and (b, a); -1 on the diagonal
    diagonal: np.ndarray  # (n,) flat indices of the diagonal of an (n, n) array
    diagonal_inf: np.ndarray  # (n, n) +inf on the diagonal, 0 elsewhere
    people: np.ndarray  # (n, 1) arange, a column
    both_rows: np.ndarray  # (2P,) i then j of every pair
    not_second: np.ndarray  # (P, n) bool: False at (pair, its second person) only
    first: tuple[int, ...]  # i as Python ints (for loops over the pairs)
    second: tuple[int, ...]  # j as Python ints


_PAIRS: dict[int, _Pairs] = {}


def _pairs(n: int) -> _Pairs:
    table = _PAIRS.get(n)
    if table is None:
        i, j = np.triu_indices(n, 1)
        index = np.full((n, n), -1)
        index[i, j] = index[j, i] = np.arange(len(i))
        diagonal_inf = np.zeros((n, n))
        np.fill_diagonal(diagonal_inf, np.inf)
        table = _Pairs(
            i,
            j,
            np.arange(len(i)),
            i * n + j,
            index,
            np.arange(n) * (n + 1),
            diagonal_inf,
            np.arange(n)[:, None],
            np.concatenate([i, j]),
            np.arange(n) != j[:, None],
            tuple(i.tolist()),
            tuple(j.tolist()),
        )
        for array in vars(table).values():
            if isinstance(array, np.ndarray):
                array.flags.writeable = False  # shared by every caller: read only
        _PAIRS[n] = table
    return table


# Shared o-space candidates of a pair: mean votes at PAIR_STRIDES, the midpoint (stride 0)
# second, in the order of the original search (ties go to the earlier candidate).
_CANDIDATE_STRIDES = np.array([PAIR_STRIDES[0], 0.0, PAIR_STRIDES[1], PAIR_STRIDES[2]])[:, None]
# Reductions called as ufunc methods: the ndarray methods and np.* wrappers add Python calls.
_add, _minimum, _maximum = np.add.reduce, np.minimum.reduce, np.maximum.reduce
# Constants met by arrays every call, as 0-d float64 arrays: the same numbers as the Python
# floats (the same loops run), without numpy converting a Python scalar each time (~0.2 us).
_ZERO, _HALF, _MINUS_ONE = np.array(0.0), np.array(0.5), np.array(-1.0)
_INF_0D = np.array(np.inf)  # not _INF, the finite cost of a blocked centre
_SMALL = np.array(1e-9)  # [m] the smallest length divided by
_BLOCK_CAP, _NEIGHBOUR_RADIUS = np.array(BLOCK_CAP), np.array(NEIGHBOUR_RADIUS)
_TIE_0D, _OSPACE_STRIDE_MIN = np.array(_TIE), np.array(OSPACE_STRIDE_MIN)
_IMAGINARY_UNIT = np.array(1j)


def _facing_rows(
    out: np.ndarray,
    f: np.ndarray,
    dead: float,
    pairs: _Pairs,
    dz: np.ndarray,
    dist: np.ndarray,
) -> None:
    """Write the facing-dependent pair features (the ``_SLOW_FROM`` columns, in order) into
    ``out`` (10, P). ``f``: unit complex facings, ``dz = z[j] - z[i]``, ``dist = |dz|``.

    A facing error is the angle of (vector to the target) x conj(facing), beyond the dead
    zone ``dead``. The shared o-space candidates of a pair are its mean votes at
    ``PAIR_STRIDES`` and its midpoint: from person i the mean vote at stride s lies along
    ``dz + s (f_i + f_j)``, from person j along ``-dz + s (f_i + f_j)``, the midpoint along
    ``dz`` and ``-dz`` (stride 0: its facing errors are the pair's own); the first candidate
    (mean vote 0.3, midpoint, 0.6, 0.9) with the smallest worse error of the two wins.
    """
    both = f.take(pairs.both_rows).reshape(2, -1)  # (2, P): f_i, f_j
    frames = both.conjugate()  # rotations into i's and j's facing frames
    towards = dz * frames  # (2, P): i -> j in i's frame, then (negated below) j -> i in j's
    towards[1] *= _MINUS_ONE
    # (2, 4, P): from i, then from j, towards the candidates (strides _CANDIDATE_STRIDES).
    q = towards[:, None, :] + _CANDIDATE_STRIDES * ((both[0] + both[1]) * frames)[:, None, :]
    err = np.abs(np.arctan2(q.imag, q.real))
    if dead:  # quantised facings: errors within half the lattice step cost nothing
        err -= dead
        np.maximum(err, 0.0, out=err)
    worse = np.maximum(err[0], err[1])  # (4, P) the worse of the two at each candidate
    pick = worse.argmin(axis=0)
    gaps = np.abs(_STRIDES * (both[0] - both[1]) - dz, out=out[3:6])
    np.minimum(err[0, 1], err[1, 1], out=out[0])
    out[1] = worse[1]
    # Reductions over two and three rows as the binary ufuncs they chain (the same
    # operations in the same order, without the reduction's set-up).
    cos = np.cos(err[:, 1])
    np.add(cos[0], cos[1], out=out[2])
    np.minimum(np.minimum(gaps[0], gaps[1]), gaps[2], out=out[6])
    out[7] = (both[0] * frames[1]).real
    out[8] = worse[pick, pairs.rows]
    # |dz + s (f_i + f_j)| / 2: the candidate's distance from i.
    np.multiply(np.abs(q[0, pick, pairs.rows]), _HALF, out=out[9])


def _pair_rows(
    z: np.ndarray, f: np.ndarray, quantum: float, f_slow: np.ndarray | None
) -> tuple[_Pairs, np.ndarray, np.ndarray]:
    """Pair features as rows ``(k, P)`` (:data:`FEATURE_NAMES`), with the index tables and
    the people's complex displacements ``(n, n)`` (a -> b). ``z`` complex positions [m], ``f``
    and ``f_slow`` unit complex facings (``f_slow`` None: the current facing)."""
    n = len(z)
    pairs = _pairs(n)
    dead = quantum / 2.0
    delta = z - z[:, None]  # (a, b): a -> b
    near = np.abs(delta)
    dz = delta.take(pairs.flat)
    dist = near.take(pairs.flat)
    rows = np.empty((len(FEATURE_NAMES), len(dz)))
    facing_part = rows[15:25]
    _facing_rows(facing_part, f, dead, pairs, dz, dist)
    rows[2:9] = facing_part[0:7]
    rows[11:14] = facing_part[7:10]
    if f_slow is not None:
        _facing_rows(facing_part, f_slow, dead, pairs, dz, dist)
    rows[0] = dist
    length2 = np.multiply(dist, dist, out=rows[1])
    if n == 2:  # no third person: nobody between the two, no common neighbour
        np.divide(_BLOCK_CAP * dist, np.maximum(dist, _SMALL), out=rows[9])
        rows[14] = 0.0
    else:
        # Third people strictly between the two (0 < along < |dz|^2 in the frame of i -> j;
        # i itself sits at 0, j is left out): their distance from the segment.
        seen = delta[pairs.i] * dz.conjugate()[:, None]  # (P, n)
        between = (seen.real > _ZERO) & (seen.real < length2[:, None])
        between &= pairs.not_second  # j itself is not between i and j
        offset = _minimum(np.where(between, np.abs(seen.imag), _BLOCK_CAP * dist[:, None]), axis=1)
        np.divide(offset, np.maximum(dist, _SMALL), out=rows[9])
        near += pairs.diagonal_inf
        close = (near < _NEIGHBOUR_RADIUS).astype(float)
        rows[14] = (close @ close).take(pairs.flat)
    rows[10] = float(dead > 0.0)
    np.multiply(dist, rows[2] + rows[3], out=rows[25])
    return pairs, rows, delta


def _complex(xy: np.ndarray) -> np.ndarray:
    return xy[:, 0] + 1j * xy[:, 1]


def _unit(theta: np.ndarray) -> np.ndarray:
    return np.cos(theta) + 1j * np.sin(theta)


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
    if n < 2:
        empty = np.zeros(0, dtype=int)
        return empty, empty, np.zeros((0, len(FEATURE_NAMES)))
    slow = None if theta_slow is None else _unit(theta_slow)
    pairs, rows, _ = _pair_rows(_complex(xy), _unit(theta), quantum, slow)
    return pairs.i, pairs.j, rows.T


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
    of the previous smoothed facing. ``keep_bonus`` is the tracker's hysteresis: it is added
    to the logit of every pair that shared a detected group in the previous frame, so that
    splitting a group takes stronger evidence than forming one (0: none). ``bias``,
    ``memory``, ``keep_bonus`` and ``member_threshold`` are chosen on the fitting frames;
    ``tuned_on`` names those frames, ``auxiliary`` the frames of other
    datasets the two regressions also learned from (weighted down; never the reported ones).

    Frames whose orientations are quantised (:func:`orientation_quantum` finds a lattice) may
    have weights of their own: ``quantised_coef`` and ``quantised_intercept`` (and the
    ``member_`` pair) are *added* to the standardised coefficients and intercept on such
    frames. They are fitted jointly with the shared weights and L2-shrunk towards zero, so
    they hold only what quantised data say differently (an orientation known to a quadrant
    is different evidence from a measured one). Empty: one set of weights for all frames.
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
    quantised_coef: tuple[float, ...] = ()
    quantised_intercept: float = 0.0
    member_quantised_coef: tuple[float, ...] = ()
    member_quantised_intercept: float = 0.0
    keep_bonus: float = 0.0
    # Set on each instance by __post_init__ (index 0: continuous orientations, 1: quantised);
    # declared ClassVar only to keep them out of the dataclass fields, so out of as_dict.
    _pair_weights: ClassVar[tuple[np.ndarray, ...]]
    _pair_biases: ClassVar[tuple[float, ...]]
    _member_weights: ClassVar[tuple[np.ndarray, ...]]
    _member_biases: ClassVar[tuple[float, ...]]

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
            quantised = len(getattr(self, prefix + "quantised_coef"))
            if quantised not in (0, len(names)):
                raise ValueError(
                    f"AffinityModel.{prefix}quantised_coef needs {len(names)} values or none, "
                    f"got {quantised}"
                )
        if not (0.0 <= self.memory < 1.0 and 0.0 <= self.facing_memory < 1.0):
            raise ValueError("AffinityModel.memory and facing_memory must be in [0, 1)")
        if not (math.isfinite(self.keep_bonus) and self.keep_bonus >= 0.0):
            raise ValueError(f"AffinityModel.keep_bonus must be >= 0, got {self.keep_bonus}")
        # Raw-feature weights (standardisation folded in): one product per evaluation; index
        # 0 for frames with continuous orientations, 1 for quantised ones.
        for prefix in ("pair_", "member_"):
            key = "" if prefix == "pair_" else "member_"
            mean = np.asarray(getattr(self, key + "mean"))
            scale = np.asarray(getattr(self, key + "scale"))
            coef = np.asarray(getattr(self, key + "coef"))
            intercept = getattr(self, key + "intercept")
            extra = getattr(self, key + "quantised_coef")
            weights = [coef / scale]
            biases = [intercept - float(mean @ weights[0])]
            if extra:
                weights.append((coef + np.asarray(extra)) / scale)
                q_intercept = intercept + getattr(self, key + "quantised_intercept")
                biases.append(q_intercept - float(mean @ weights[1]))
            else:
                weights.append(weights[0])
                biases.append(biases[0])
            object.__setattr__(self, f"_{prefix}weights", tuple(weights))
            object.__setattr__(self, f"_{prefix}biases", tuple(biases))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AffinityModel:
        """From the plain dict stored in :data:`AFFINITY` (lists become tuples)."""
        fields = dict(data)
        for key in ("mean", "scale", "coef", "member_mean", "member_scale", "member_coef"):
            fields[key] = tuple(fields.get(key, ()))
        for key in ("quantised_coef", "member_quantised_coef"):
            fields[key] = tuple(fields.get(key, ()))
        fields["tuned_on"] = tuple(fields.get("tuned_on", ()))
        fields["auxiliary"] = tuple(fields.get("auxiliary", ()))
        for key in ("objective", "fit_options", "inner_validation"):  # provenance only
            fields.pop(key, None)
        return cls(**fields)

    def as_dict(self) -> dict[str, Any]:
        """The plain dict :meth:`from_dict` reads (what ``AFFINITY`` stores)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    def logits(self, features: np.ndarray, quantised: bool = False) -> np.ndarray:
        """Pair logits (without ``bias``) of pair features ``(P, k)``; ``quantised``: the
        frame's orientations are quantised (its own weights, when the model has them)."""
        q = int(bool(quantised))
        return features @ self._pair_weights[q] + self._pair_biases[q]

    def member_logits(self, features: np.ndarray, quantised: bool = False) -> np.ndarray:
        """Membership logits of member features ``(..., k)``."""
        q = int(bool(quantised))
        return features @ self._member_weights[q] + self._member_biases[q]

    def member_logits_rows(self, rows: np.ndarray, quantised: bool = False) -> np.ndarray:
        """Membership logits of member features given as rows ``(k, ...)``."""
        q = int(bool(quantised))
        flat = self._member_weights[q] @ rows.reshape(len(rows), -1)
        return flat.reshape(rows.shape[1:]) + self._member_biases[q]


# -- correlation clustering ----------------------------------------------------------------
_PARTITIONS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _partitions(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Every partition of ``m`` people: labels ``(B, m)`` (restricted growth strings: each
    cluster labelled by the order of its first member), fewest clusters first and then in
    lexicographic order, and which pairs (np.triu_indices order) share a cluster
    ``(B, m (m - 1) / 2)``. Built once per size."""
    table = _PARTITIONS.get(m)
    if table is None:
        strings: list[list[int]] = [[0]]
        for _ in range(m - 1):
            strings = [s + [c] for s in strings for c in range(max(s) + 2)]
        strings.sort(key=lambda s: (max(s), s))
        labels = np.array(strings)
        i, j = np.triu_indices(m, 1)
        table = (labels, (labels[:, i] == labels[:, j]).astype(float))
        for array in table:
            array.flags.writeable = False
        _PARTITIONS[m] = table
    return table


def correlation_clustering(n: int, i: np.ndarray, j: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Labels maximising the summed weight ``w`` of the pairs ``(i, j)`` put together
    (weights may be negative; a pair listed twice keeps its last weight). See
    :func:`_cluster`."""
    weights = np.zeros((n, n))
    weights[i, j] = w
    weights[j, i] = w
    pairs = _pairs(n)
    return np.array(_cluster(weights.take(pairs.flat), pairs))


def _cluster(pair_weights: np.ndarray, pairs: _Pairs) -> list[int]:
    """Correlation clustering of people whose pair weights are ``pair_weights`` (in
    np.triu_indices order): labels (each a person's index, one per cluster) as a list,
    maximising the summed weight of the pairs put together.

    An optimal clustering never puts together people from two components of the graph of
    positive weights (splitting such a cluster along the components removes only negative
    weights), so each component is solved on its own: one whose pairs are all positive stays
    whole; else, up to ``EXACT_CLUSTERING_MAX`` people, exactly, by scoring all its
    partitions (ties: fewest clusters, then :func:`_partitions`' order); beyond, by a greedy
    search (:func:`_greedy_clustering`).
    """
    n = len(pairs.diagonal)
    # Python lists: for a handful of people, per-element numpy indexing costs more than it
    # saves.
    labels = list(range(n))
    firsts, seconds = pairs.first, pairs.second
    # Components of the positive pairs (union-find, the smaller root wins).
    root = list(range(n))
    positive = []
    for k, weight in enumerate(pair_weights.tolist()):
        if weight > 0.0:
            positive.append(k)
            a, b = firsts[k], seconds[k]
            while root[a] != a:
                a = root[a]
            while root[b] != b:
                b = root[b]
            if a != b:
                root[max(a, b)] = min(a, b)
    if not positive:
        return labels
    tops = []
    for a in range(n):
        while root[a] != a:
            a = root[a]
        tops.append(a)
    edges = [0] * n  # positive pairs per component (by its root)
    for k in positive:
        edges[tops[firsts[k]]] += 1
    components: dict[int, list[int]] = {}  # components with a positive pair: sorted members
    for a, top in enumerate(tops):
        if edges[top]:
            components.setdefault(top, []).append(a)
    for top, members in components.items():
        m = len(members)
        if edges[top] == m * (m - 1) // 2:
            # Every pair positive: any split would lose weight, so the whole component.
            for a in members:
                labels[a] = members[0]
        elif m > EXACT_CLUSTERING_MAX:
            square = pair_weights[pairs.index[np.ix_(members, members)]]
            np.fill_diagonal(square, 0.0)
            sub = _greedy_clustering(square.tolist())
            for local, a in enumerate(members):
                labels[a] = members[sub[local]]
        else:
            partition_labels, together = _partitions(m)
            local_pairs = _pairs(m)
            index = np.array(members)
            inside = pair_weights[pairs.index[index[local_pairs.i], index[local_pairs.j]]]
            best = (together @ inside).argmax()
            for a, label in zip(members, partition_labels[best].tolist()):
                labels[a] = members[label]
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


# -- o-space centres and learned membership ---------------------------------------------------
def _ospace(zf: np.ndarray, weight: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Complex o-space centres ``(G,)`` [m] of the groups in ``weight`` ``(G, n)`` (float
    0/1; ``size`` its row sums, ``(G, 1)``); ``zf`` ``(n, 2)``: complex positions, facings."""
    sums = (weight @ zf) / size  # (G, 2): centroid, mean facing
    spread = _add(np.abs(zf[:, 0] - sums[:, 0:1]) * weight, axis=1) / size[:, 0]
    return sums[:, 0] + np.maximum(spread, _OSPACE_STRIDE_MIN) * sums[:, 1]


def ospace_centers(
    xy: np.ndarray, facing: np.ndarray, member_mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """O-space centres ``(G, 2)`` [m] of groups given as a ``(G, n)`` member mask, and the
    members' mean distance to them ``(G,)``.

    A group's centre is the mean of its members' votes (GCFF's rule), each a stride in front
    of its member; the stride is the members' mean distance to their centroid (at least
    ``OSPACE_STRIDE_MIN``), the rule :func:`fjoin_env.recorded.ospace_center` uses for the
    recorded ground truth: inward-facing rings give their centroid, side-by-side pairs a
    point in front of them. ``facing`` is ``(n, 2)`` unit vectors.
    """
    mask = member_mask.astype(float)
    z = _complex(xy)
    zf = np.stack([z, _complex(facing)], axis=1)
    centers = _ospace(zf, mask, mask.sum(axis=1, keepdims=True))
    radii = (np.abs(z[None, :] - centers[:, None]) * mask).sum(axis=1) / mask.sum(axis=1)
    return np.stack([centers.real, centers.imag], axis=1), radii


def _member_rows(
    z: np.ndarray,
    fc: np.ndarray,
    fc_slow: np.ndarray,
    dead: float,
    centers: np.ndarray,
    mask: np.ndarray,
    logits: np.ndarray,
    delta: np.ndarray,
    weight: np.ndarray | None = None,
    size: np.ndarray | None = None,
    logits_inf: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Everyone's membership features for each group as rows ``(k, G, n)``
    (:data:`MEMBER_FEATURE_NAMES`). ``fc``, ``fc_slow``: conjugated unit complex facings
    (the same object when there is no smoothed facing); ``centers`` complex ``(G,)``,
    ``mask`` bool ``(G, n)``, ``logits`` pair logits ``(n, n)`` (zero diagonal), ``delta``
    complex displacements ``(n, n)`` (a -> b); ``weight``, ``size``: ``mask`` as floats and
    its row sums ``(G, 1)`` when already at hand, ``logits_inf`` the logits with a +inf
    diagonal. Also returns each group's ring radius (its members' mean distance to the
    centre) ``(G,)``."""
    out = np.empty((len(MEMBER_FEATURE_NAMES),) + mask.shape)
    v = centers[:, None] - z  # (G, n) person -> centre
    r = np.abs(v, out=out[0])
    towards = v * fc
    err = np.abs(np.arctan2(towards.imag, towards.real, out=out[3]), out=out[3])
    if dead:
        err -= dead
        np.maximum(err, 0.0, out=err)
    if fc_slow is fc:
        out[4:6] = err  # the smoothed facing's error and the smaller of the two: the same
    else:
        towards = v * fc_slow
        slow = np.abs(np.arctan2(towards.imag, towards.real, out=out[4]), out=out[4])
        if dead:
            slow -= dead
            np.maximum(slow, 0.0, out=slow)
        np.minimum(err, out[4], out=out[5])
    np.multiply(err, r, out=out[6])
    if weight is None or size is None:
        weight = mask.astype(float)
        size = _add(weight, axis=1, keepdims=True)
    if logits_inf is None:
        logits_inf = logits + _pairs(len(z)).diagonal_inf
    ring = _add(r * weight, axis=1, keepdims=True) / size  # the members' mean distance
    np.subtract(r, ring, out=out[1])
    np.abs(out[1], out=out[2])
    count = np.subtract(size, weight, out=out[9])  # members other than this person (>= 1)
    np.divide(weight @ logits, count, out=out[7])
    # The weakest pair logit to another member (oneself: the +inf diagonal of logits_inf).
    _minimum(np.where(mask[:, None, :], logits_inf, _INF_0D), axis=2, out=out[8])
    # Visibility: person k nearer the centre than person a whose projection on the line
    # a -> centre falls between them (along = (k - a) . (centre - a) in (0, |v| (|v| - _TIE));
    # nearer the centre already makes along > 0); its distance from that line. The margin
    # matters: the other member of a pair projects exactly onto the pair's centre (the
    # centre lies on the circle over the two), which must not count as in between.
    seen = delta * v.conjugate()[:, :, None]  # (G, a, k)
    short = r - _TIE_0D
    between = r[:, None, :] < short[:, :, None]
    between &= seen.real < (r * short)[:, :, None]
    offset = _minimum(np.where(between, np.abs(seen.imag), _BLOCK_CAP * r[:, :, None]), axis=2)
    np.divide(offset, np.maximum(r, _SMALL), out=out[10])
    return out, ring[:, 0]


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

    ``facing``, ``facing_slow`` ``(n, 2)`` unit vectors, ``centers`` (G, 2) [m] and
    ``member_mask`` (G, n) describe the groups (at least two members each), ``logits`` (n, n)
    the pair logits (any diagonal), ``dead`` [rad] the facing error that costs nothing.
    """
    z = _complex(xy)
    fc = _complex(facing).conjugate()
    fc_slow = fc if facing_slow is facing else _complex(facing_slow).conjugate()
    square = np.array(logits, dtype=float)
    np.fill_diagonal(square, 0.0)
    delta = z[None, :] - z[:, None]
    rows, _ = _member_rows(
        z, fc, fc_slow, dead, _complex(centers), np.asarray(member_mask, bool), square, delta
    )
    return np.moveaxis(rows, 0, -1)


def _by_first_member(mask: np.ndarray) -> np.ndarray:
    return mask[mask.argmax(axis=1).argsort(kind="stable")]


def _affinity_groups(
    z: np.ndarray,
    f: np.ndarray,
    f_slow: np.ndarray,
    dead: float,
    delta: np.ndarray,
    w: np.ndarray,
    model: AffinityModel,
    bias: float,
    threshold: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Groups from pair logits ``w`` (smoothed, without bias; np.triu_indices order): a member
    mask ``(G, n)`` (groups ordered by their first member), complex o-space centres ``(G,)``
    and ring radii (members' mean distance to the centre) ``(G,)``.

    The correlation clustering of ``w + bias`` proposes groups; then, as GCFF alternates
    labelling and centres, each group's o-space centre is placed and everyone joins the group
    whose learned membership logit is best, when it exceeds ``threshold`` (else no group),
    until the groups stop changing (at most ``MEMBER_ITERATIONS`` times); last, groups merge
    while a union explains its members better (:func:`_merge_groups`). ``z``, ``f``,
    ``f_slow``: complex positions [m] and unit facings (``f_slow is f`` when there is no
    smoothed facing); ``delta`` (n, n) complex a -> b.
    """
    n = len(z)
    pairs = _pairs(n)
    logits = w[pairs.index]
    logits.flat[pairs.diagonal] = 0.0
    clusters = _cluster(w + bias, pairs)
    # Clusters of two or more, ordered by their first member.
    first: dict[int, int] = {}
    counts = [0] * n
    for a, label in enumerate(clusters):
        first.setdefault(label, a)
        counts[label] += 1
    sizable = sorted((a, label) for label, a in first.items() if counts[label] >= 2)
    if not sizable:
        return np.zeros((0, n), dtype=bool), np.zeros(0, dtype=complex), np.zeros(0)
    rows = [[label == s for label in clusters] for _, s in sizable]
    mask = np.array(rows)
    fc = f.conjugate()
    fc_slow = fc if f_slow is f else f_slow.conjugate()
    zf = np.array([z, f]).T
    logits_inf = logits + pairs.diagonal_inf

    def scores_of(groups: np.ndarray) -> tuple[np.ndarray, ...]:
        # Membership logits for the groups and, in the same pass, for the union of every two
        # of them (what the merge step needs once the groups settle).
        g = len(groups)
        if g > 1:
            table = _pairs(g)
            every = np.concatenate([groups, groups[table.i] | groups[table.j]])
        else:
            every = groups
        weight = every.astype(float)
        size = _add(weight, axis=1, keepdims=True)
        centres = _ospace(zf, weight, size)
        rows, ring = _member_rows(
            z, fc, fc_slow, dead, centres, every, logits, delta, weight, size, logits_inf
        )
        scores = model.member_logits_rows(rows, dead > 0.0)
        return scores[:g], every[g:], scores[g:], centres[:g], ring[:g]

    scores: tuple[np.ndarray, ...] | None = None
    for _ in range(MEMBER_ITERATIONS):
        scores = scores_of(mask)
        own = scores[0]
        if len(own) == 1:  # one group: its members are whoever clears the threshold
            new = own > threshold
        else:
            joined = _maximum(own, axis=0) > threshold
            new = (own.argmax(axis=0) == pairs.people[: len(mask)]) & joined
        new_rows = [row for row in new.tolist() if sum(row) >= 2]  # groups of two or more
        if new_rows == rows:
            break
        scores = None
        if not new_rows:
            return np.zeros((0, n), dtype=bool), np.zeros(0, dtype=complex), np.zeros(0)
        mask = _by_first_member(np.array(new_rows))
        rows = mask.tolist()
    # Merge two groups while a union explains its members better than its two parts: GCFF's
    # label cost prefers one o-space to two when the votes allow it; here every member of
    # the union must clear the threshold at the union's o-space centre and the members'
    # summed membership logits must exceed those of the two groups apart (the best merge
    # first). A wide ring whose opposite members are too far apart for their pair evidence
    # to agree is found whole this way.
    while True:
        if scores is None:
            scores = scores_of(mask)
        own, unions, union_scores, centers, radii = scores
        if len(mask) < 2:
            break
        clears = np.logical_and.reduce(union_scores > threshold, axis=1, where=unions)
        if not clears.any():  # the usual case: no union is a group at all
            break
        table = _pairs(len(mask))
        total = _add(own * mask, axis=1)
        gain = _add(union_scores * unions, axis=1) - total[table.i] - total[table.j]
        gain[~clears] = -np.inf
        k = gain.argmax()
        if not gain[k] > 0.0:
            break
        keep = np.ones(len(mask), dtype=bool)
        keep[[table.i[k], table.j[k]]] = False
        mask = _by_first_member(np.concatenate([mask[keep], unions[k : k + 1]]))
        scores = None
    return mask, centers, radii


def _detect_affinity(
    xy: np.ndarray,
    theta: np.ndarray,
    model: AffinityModel,
    params: GroupParams,
    theta_slow: np.ndarray | None = None,
    previous_logits: np.ndarray | None = None,
    previous_together: np.ndarray | None = None,
) -> tuple[GroupDetection, np.ndarray]:
    """Affinity detection on metric input; returns the detection and its pair logits
    (smoothed, without bias or hysteresis; np.triu_indices order).

    ``previous_logits`` (n, n), NaN where unknown, are last frame's logits of the same people;
    ``previous_together`` (n, n) bool, whether two of them shared a group last frame (their
    logit gets ``model.keep_bonus`` for this frame's grouping only).
    """
    n = len(xy)
    quantum = _resolve_quantum(params, theta)
    if n < 2:
        no_labels = np.full(n, -1, dtype=int)
        return GroupDetection([], np.arange(n), no_labels, 0.0, quantum), np.zeros(0)
    z = xy @ _TO_COMPLEX
    f = np.exp(_IMAGINARY_UNIT * theta)
    f_slow = f if theta_slow is None else np.exp(_IMAGINARY_UNIT * theta_slow)
    pairs, rows, delta = _pair_rows(z, f, quantum, None if theta_slow is None else f_slow)
    q = int(quantum > 0.0)
    w = model._pair_weights[q] @ rows + model._pair_biases[q]
    if previous_logits is not None and model.memory > 0:
        before = previous_logits.take(pairs.flat)
        w = np.where(np.isfinite(before), model.memory * before + (1.0 - model.memory) * w, w)
    grouping = w
    if previous_together is not None and model.keep_bonus > 0:
        grouping = w + model.keep_bonus * previous_together.take(pairs.flat)
    mask, centers, radii = _affinity_groups(
        z, f, f_slow, quantum / 2.0, delta, grouping, model, model.bias, model.member_threshold
    )
    if len(mask) == 0:
        return GroupDetection([], np.arange(n), np.full(n, -1), 0.0, quantum), w
    # Each group's summed pair logits (with bias and hysteresis).
    inside = (mask[:, pairs.i] & mask[:, pairs.j]) @ (grouping + model.bias)
    centers_xy = centers.view(float).reshape(-1, 2)  # (x, y) rows: the complex parts
    # Members and labels in Python: a few people, a group or two (the groups are disjoint).
    labels = [-1] * n  # -1: no group
    groups = []
    for k, (row, radius, summed) in enumerate(zip(mask.tolist(), radii.tolist(), inside.tolist())):
        members = [a for a in range(n) if row[a]]
        for a in members:
            labels[a] = k
        groups.append(DetectedGroup(np.array(members), centers_xy[k], radius, -summed))
    singletons = np.array([a for a in range(n) if labels[a] < 0], dtype=int)
    # One group (the usual frame): the sum is its own summed logits.
    energy = groups[0].cost if len(groups) == 1 else -float(_add(inside))
    detection = GroupDetection(groups, singletons, np.array(labels), energy, quantum)
    return detection, w


_TO_COMPLEX = np.array([1.0, 1j])  # xy (n, 2) @ this: positions as complex numbers


def _as_people(x: np.ndarray, y: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    try:
        people = np.array((x, y, theta), dtype=float)  # one call in the usual case
    except ValueError:  # differing shapes: ravel each, then lengths must agree
        parts = [np.asarray(a, dtype=float).ravel() for a in (x, y, theta)]
        if not len(parts[0]) == len(parts[1]) == len(parts[2]):
            lengths = ", ".join(str(len(a)) for a in parts)
            raise ValueError(f"x, y, theta must have equal lengths, got {lengths}") from None
        people = np.array(parts)
    people = people.reshape(3, -1)
    if not np.logical_and.reduce(np.isfinite(people), axis=None):
        raise ValueError("x, y and theta must be finite")
    return people[:2].T, people[2]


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
    models, :func:`default_affinity` unless ``affinity`` is given; of ``params`` only
    ``orientation_quantum`` matters) or ``"votes"`` (the facility-location vote model with
    ``params``). Centres come back in the input's units. The affinity method takes about
    0.2 ms of one core for up to ten people (``docs/groups.md``).
    """
    if not metres_per_unit > 0:
        raise ValueError(f"metres_per_unit must be > 0, got {metres_per_unit}")
    _check_method(method)
    xy, theta = _as_people(x, y, theta)
    if metres_per_unit != 1.0:
        xy = xy * metres_per_unit
    params = params or _DEFAULT_PARAMS
    if method == "votes":
        detection, _ = _detect_metres(xy, theta, params)
    else:
        detection, _ = _detect_affinity(xy, theta, affinity or default_affinity(), params)
    return _to_input_units(detection, metres_per_unit) if metres_per_unit != 1.0 else detection


_DEFAULT_PARAMS = GroupParams()


def together_in(detection: GroupDetection, n: int) -> np.ndarray:
    """(n, n) bool: whether two people share a group of ``detection`` (False on the
    diagonal)."""
    together = np.zeros((n, n), dtype=bool)
    for g in detection.groups:
        together[np.ix_(g.members, g.members)] = True
    np.fill_diagonal(together, False)
    return together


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
        self._prev_together = np.zeros((0, 0), dtype=bool)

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
        theta_slow: np.ndarray | None
        mapping, theta_slow = self.follower.step(xy, theta, ids)
        if self.follower.facing_memory == 0:
            theta_slow = None
        if self.affinity is not None:
            previous = np.full((len(xy), len(xy)), np.nan)
            prev_k = np.flatnonzero(mapping >= 0)
            cur_k = mapping[prev_k]
            previous[np.ix_(cur_k, cur_k)] = self._prev_logits[np.ix_(prev_k, prev_k)]
            together = np.zeros((len(xy), len(xy)), dtype=bool)
            together[np.ix_(cur_k, cur_k)] = self._prev_together[np.ix_(prev_k, prev_k)]
            detection, w = _detect_affinity(
                xy, theta, self.affinity, self.params, theta_slow, previous, together
            )
            logits = np.full((len(xy), len(xy)), np.nan)
            if len(xy) >= 2:
                table = _pairs(len(xy))
                logits[table.i, table.j] = logits[table.j, table.i] = w
            self._prev_logits = logits
            self._prev_together = together_in(detection, len(xy))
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
