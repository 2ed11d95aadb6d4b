"""The first-order-synergy (FOS) core of Kautham's synergy-guided planners, on numpy arrays.

Kautham (src/planner/omplg) guides three planners by a synergy tree (`kautham.synergy`):

* `upstream_cost` - omplFOSRRTStar's objective (FOSUpstreamCriterionOptimizationObjective): a motion
  a -> b costs the integral along it of |f(q)| - f(q)·u, u the unit direction of the motion and f the
  tree's vector field (the unit offset of the cell's synergy): zero when moving with the field,
  2·length against it. Kautham sums the integrand at the motion's validity-checking segments without
  dividing by their count (so its cost grows with length squared); here it is the integral (the
  left Riemann sum over the same segments, divided by their count), the upstream criterion of
  VF-RRT that the objective is named after.
* `alignment_cost` - omplFOSTRRT's objective (FOSOptimizationObjective): the length of the motion
  times how badly its velocity (scaled by the tree's velocity limits) aligns with the synergy of the
  cell at its midpoint (0 along the offset, growing away from it, capped at 100; 100 outside the
  tree's position box); `zos_distance` is its pre-solve cost (distance to the position synergy's box,
  measured here in the normalised coordinates the box is given in).
* `vf_direction` - omplFOSVFRRT's extension direction: VF-RRT's (Ko, Kim and Park, 2014) blend of the
  sample's direction with the tree's vector field.
* `fos_steer` - omplFOSRRT's extension (FOSRRT::new_qRand): from q_near towards a sample, a velocity
  drawn between the sample's direction and the cell synergy's box, integrated over `time_step`.

Configurations are the tree's DOFs in Kautham's order (actuated base translations, then joints): for
the Rn spaces mjxplan makes of Kautham problems (R2, R3, joints) that is the planning vector itself.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ...errors import UserError
from ...kautham.synergy import Synergy, SynergyTree, read_synergy_tree

MAX_COST = 100.0  # Kautham's cap on an alignment factor
_EPS = np.finfo(float).eps


@lru_cache(maxsize=8)
def _cached_tree(path: str, mtime_ns: int) -> SynergyTree:
    return read_synergy_tree(path)


def load_tree(path: str, space, planner: str) -> SynergyTree:
    """The synergy tree at `path`, checked against the planning space (one-line UserError)."""
    import os

    if not path:
        raise UserError(f"planner {planner} needs a synergy tree file (params.synergy_tree, or the problem's "
                        "<SynergyTree synergyTree=.../>)")
    try:
        mtime = os.stat(path).st_mtime_ns
    except OSError:
        raise UserError(f"planner {planner}: synergy tree file not found: {path}") from None
    tree = _cached_tree(str(path), mtime)
    if space.kind != "Rn" or space.dim != tree.dim:
        raise UserError(f"planner {planner}: synergy tree {path} has {tree.dim} DOFs, the problem plans "
                        f"{space.dim} coordinates of a {space.kind} space (only Rn spaces of as many DOFs are "
                        "supported)")
    return tree


# -- omplFOSRRTStar: the upstream criterion -------------------------------------------

def upstream_cost(tree: SynergyTree, A, B, segment: float) -> np.ndarray:
    """Cost [m] of the motions A[i] -> B[i] ([m, n] each): the upstream integral of |f| - f·u along each.

    The integrand is evaluated at the start of each of the ceil(length / segment) segments.
    """
    A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(B, dtype=float))
    D = B - A
    length = np.linalg.norm(D, axis=1)
    if not len(A):
        return length
    nseg = np.maximum(1, np.ceil(length / segment - 1e-9)).astype(np.int64)
    top = int(nseg.max())
    t = np.arange(top)[None, :] / nseg[:, None]  # [m, top] fractions; entries past nseg are masked
    Q = A[:, None, :] + t[..., None] * D[:, None, :]
    F = tree.field(Q)  # [m, top, n]
    u = D / np.where(length > 0, length, 1.0)[:, None]
    integrand = np.linalg.norm(F, axis=-1) - np.einsum("mtn,mn->mt", F, u)
    mask = np.arange(top)[None, :] < nseg[:, None]
    return length * (integrand * mask).sum(axis=1) / nseg


# -- omplFOSTRRT: alignment with the cell's synergy -----------------------------------

def alignment(s: Synergy, v) -> float:
    """Kautham's `Synergy::alignment`: sqrt((1-c)/(1+c)), c a Gaussian-shaped similarity of v's direction to s.offset."""
    b = s.offset
    xb = float(np.dot(v, b))
    if abs(xb) < _EPS:
        return 1.0
    bb = float(np.dot(b, b))
    a2 = np.maximum(s.eig ** 2, _EPS)  # a zero half-size: a very narrow, not a singular, box
    spread = float(b @ s.axes @ np.diag(s.eig ** 2) @ s.axes.T @ b)
    p = 1.0 - math.erf(bb / math.sqrt(2.0 * spread)) if spread > 0 else 0.0
    y = np.asarray(v, dtype=float) * bb / xb - b
    maha = float(y @ s.axes @ np.diag(1.0 / a2) @ s.axes.T @ y)
    c = p + (1.0 - p) * math.copysign(1.0, xb) * math.exp(-0.5 * maha)
    if c < -1.0 + _EPS:
        return math.inf
    return math.sqrt(max(0.0, 1.0 - c) / (1.0 + c))


def alignment_cost(tree: SynergyTree, a, b) -> float:
    """FOSOptimizationObjective::motionCost of a -> b: min(alignment, 100) x length (100 x length off the tree)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.linalg.norm(b - a))
    k = int(tree.cell(0.5 * (a + b)))
    if k < 0:
        return MAX_COST * length
    v = (b - a) / tree.vel_limits
    return min(alignment(tree.synergies[k], v), MAX_COST) * length


def zos_distance(tree: SynergyTree, q) -> float:
    """Distance from q (normalised by the position limits) to the position synergy's box: 0 inside."""
    lo, hi = tree.pos_limits[:, 0], tree.pos_limits[:, 1]
    z = (np.asarray(q, dtype=float) - lo) / (hi - lo) - tree.position.offset
    U, a = tree.position.axes, tree.position.eig
    y = U @ np.clip(z @ U, -a, a)
    return float(np.linalg.norm(z - y))


# -- omplFOSRRT: synergy-shaped extension ---------------------------------------------

def fos_steer(tree: SynergyTree, rng: np.random.Generator, q_rand, q_near, max_distance: float,
              time_step: float) -> np.ndarray:
    """FOSRRT::new_qRand: the new state reached from q_near towards q_rand, shaped by q_near's cell synergy.

    The sample's velocity v (scaled by the velocity limits and time step, at most 1 per DOF) is
    blended with the point of the synergy box in the direction of v from its offset: vC = c·vFos +
    (1 - c)·vEps, c = sqrt(U(0, 1)), vEps = v stretched to max_distance / time_step. When the
    motion is against the synergy (v·b < 0) or q_near is off the tree, the plain RRT step is taken.
    """
    q_rand, q_near = np.asarray(q_rand, dtype=float), np.asarray(q_near, dtype=float)
    dq = q_rand - q_near
    norm_dq = float(np.linalg.norm(dq))
    if norm_dq == 0.0:
        return q_rand.copy()
    k = int(tree.cell(q_near))
    lv = tree.vel_limits
    v = dq / lv / time_step
    v = v / max(1.0, float(np.max(np.abs(v))))
    if k >= 0 and float(np.dot(v, tree.synergies[k].offset)) >= 0.0:
        s = tree.synergies[k]
        v_eps = v * (max_distance / time_step / float(np.linalg.norm(v)))
        x = v - s.offset
        nx = float(np.linalg.norm(x))
        x = x / nx if nx > 0 else x
        v_fos = s.offset + s.axes @ (s.eig * (x @ s.axes))
        c = math.sqrt(rng.random())
        return q_near + time_step * ((c * v_fos + (1.0 - c) * v_eps) * lv)
    return q_near + min(max_distance / norm_dq, 1.0) * dq


# -- omplFOSVFRRT: VF-RRT's direction on the synergies' vector field -----------------

def vf_direction(v_rand, v_field, lam: float) -> np.ndarray:
    """VF-RRT's new direction (Ko et al. 2014, as OMPL's and Kautham's VFRRT): between the unit
    sample direction v_rand and the unit field v_field, pulled towards the field the more the
    larger `lam` (lambda x |field| / mean |field|).

    omega, the chord between the result and v_field, comes from the truncated-exponential inverse
    CDF at sigma = |v_rand - v_field|^2 / 4; alpha, beta solve |alpha f + beta r| = 1 with
    |alpha f + beta r - f| = omega. Parallel directions (where those equations degenerate) give v_rand.
    """
    sigma = 0.25 * float(np.sum((v_rand - v_field) ** 2))
    if lam <= 0:
        return v_rand
    if lam < 1e-8:  # the gain decays geometrically while exploring inefficiently: the lam -> 0 limit
        z = 2.0 * sigma
    else:
        # sigma * lam / phi = sigma * (1 - exp(-2 lam)), computed without cancellation
        z = -math.log1p(-min(sigma * -math.expm1(-2.0 * lam), 1.0 - 1e-16)) / lam
    w2 = 2.0 * z
    c = float(np.dot(v_field, v_rand))
    cc_1 = c * c - 1.0
    if abs(cc_1) < 1e-12:
        return v_rand
    root = math.sqrt(max(0.0, cc_1 * w2 * (w2 - 4.0)))
    beta = -root / (2.0 * cc_1)
    sign = -1.0 if beta < 0 else 1.0
    beta *= sign
    alpha = (sign * c * root + cc_1 * (2.0 - w2)) / (2.0 * cc_1)
    return alpha * v_field + beta * v_rand


__all__ = ["MAX_COST", "alignment", "alignment_cost", "fos_steer", "load_tree", "upstream_cost", "vf_direction", "zos_distance"]
