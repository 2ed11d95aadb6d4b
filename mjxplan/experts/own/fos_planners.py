"""Kautham's synergy-guided planners, our implementation: FOSRRTstar, FOSRRT, FOSTRRT, FOSVFRRT.

Written after Kautham's sources (src/planner/omplg: omplFOSRRTStarplanner, FOSRRT, omplFOSTRRTplanner,
TRRT, the FOS objectives); not their code. Each takes the synergy tree from the `synergy_tree`
parameter (a file path; `mjxplan solve` fills it from the problem's `<SynergyTree synergyTree=.../>`,
resolved against the problem's folder) and plans in an Rn space of the tree's dimension.

* FOSRRTstar (Kautham's omplFOSRRTStar): RRT* (k-nearest by default, OMPL's RRTstar defaults)
  minimising the upstream cost of `fos.upstream_cost` instead of length. Like OMPL's RRT* under an
  objective that is never satisfied, it refines until the budget (iterations or time) is spent and
  returns the cheapest path to the goal. `use_admissible_heuristic` is accepted for Kautham's
  "Admissible Cost2Come" and, as in OMPL without pruning or rejection sampling, changes nothing.
* FOSRRT (omplFOSRRT): RRT whose extensions are shaped by the synergy of q_near's cell
  (`fos.fos_steer`) with probability `pmd_bias` (1), plain RRT steps otherwise; `time_step` (1)
  scales the synergy velocities. As Kautham's, the shaped step is not limited to `range`.
* FOSTRRT (omplFOSTRRT): Kautham's own TRRT (src/planner/omplg/TRRT.cpp, not OMPL's current one)
  on the alignment objective (`fos.alignment_cost`): our TRRT (experts/own/trrt.py: parameters,
  defaults, minimum expansion control, Metropolis test with its temperature) with the test taken on
  the motion's cost slope, cost / length, as Kautham's TRRT does, instead of a state-cost rise.
  Until the tree enters the position synergy's box the cost is the distance to that box. k_constant
  0 means the objective's average state cost (a constant 0.05).
* FOSVFRRT (omplFOSVFRRT): VF-RRT (Ko, Kim and Park 2014; OMPL's VFRRT) on the tree's vector field:
  each extension turns the sample's direction towards the field (`fos.vf_direction`) with a gain
  lambda (initial_lambda, 1) that every update_freq (20) steps is scaled by 1 - inefficiency +
  exploration (0.25); a new node closer than inefficiency_threshold (1) x range to the tree counts
  as inefficient. Kautham's extension always steps `range` along the new direction
  (use_original_extend, on); off, a goal sample within range is reached exactly (Kautham's demos
  turn it off: an exact goal is otherwise never hit). range 0 means the validity resolution.

Reported costs (PlanResult.cost) are path lengths, as for every geometric expert; `fos_cost` holds
the last solution's cost under the planner's own objective (before simplification). Simplification,
when on, shortens by length like every expert's, where Kautham's OMPL simplifier weighs shortcuts by
the objective: Kautham's synergy demos turn it off (`_Simplify Solution` 0).
"""
from __future__ import annotations

import math

import numpy as np

from .base import RANGE_FRACTION, OwnPlanner, Tree
from .trrt import COST_RANGE_FRACTION, TRRT
from .fos import alignment_cost, fos_steer, load_tree, upstream_cost, vf_direction, zos_distance

_AVERAGE_STATE_COST = 0.05  # FOSOptimizationObjective::stateCost, a constant: TRRT's automatic k_constant


class _Guided(OwnPlanner):
    """A planner guided by a synergy tree: the `synergy_tree` parameter, required."""

    def __init__(self, checker, config):
        self.tree = None
        super().__init__(checker, config)
        if self.tree is None:
            self.close()
            load_tree("", self.space, self.name)  # raises the one-line "needs a synergy tree" error
        self.fos_cost = math.inf

    def setSynergyTree(self, value: str) -> None:  # noqa: N802 (setter names are the parameters)
        self.tree = load_tree(value, self.space, self.name)

    def setRange(self, value: float) -> None:  # noqa: N802
        self.range = self.positive("range", value, zero_ok=True)

    def setGoalBias(self, value: float) -> None:  # noqa: N802
        self.goal_bias = self.positive("goal_bias", value, zero_ok=True, most=1.0)

    def _path(self, tree: Tree, i: int) -> list:
        return [tree.q[j].copy() for j in tree.path_to(i)]

    def _upstream_path(self, tree: Tree, i: int) -> list:
        """The path root .. i, its upstream cost kept in `fos_cost`."""
        path = self._path(tree, i)
        q = np.array(path)
        self.fos_cost = float(upstream_cost(self.tree, q[:-1], q[1:], self.config.resolution * self.max_extent).sum())
        return path


class FOSRRTstar(_Guided):
    name = "FOSRRTstar"

    def defaults(self) -> None:
        self.range, self.goal_bias = 0.0, 0.05
        self.rewire_factor, self.k_nearest, self.delay_cc, self.admissible = 1.1, True, True, True

    def setRewireFactor(self, value: float) -> None:  # noqa: N802
        self.rewire_factor = self.positive("rewire_factor", value)

    def setKNearest(self, value: bool) -> None:  # noqa: N802
        self.k_nearest = bool(value)

    def setDelayCC(self, value: bool) -> None:  # noqa: N802
        self.delay_cc = bool(value)

    def setAdmissibleCostToCome(self, value: bool) -> None:  # noqa: N802
        self.admissible = bool(value)  # only OMPL's pruning/rejection use it; neither is on here

    def _neighbours(self, tree: Tree, q, near: int, step: float) -> np.ndarray:
        n, d = tree.n, self.dim
        dist = tree.distances(q)
        if self.k_nearest:
            k = min(n, int(math.ceil(self.rewire_factor * (math.e + math.e / d) * math.log(n + 1))))
            nbh = np.argpartition(dist, k - 1)[:k] if k < n else np.arange(n)
        else:  # OMPL's r_rrt with the space's bounding box as its measure
            measure = float(np.prod(np.subtract(self.space.high, self.space.low)))
            ball = math.pi ** (d / 2) / math.gamma(d / 2 + 1)
            r_rrt = self.rewire_factor * 2 * (1 + 1 / d) ** (1 / d) * (measure / ball) ** (1 / d)
            r = min(step, r_rrt * (math.log(n + 1) / (n + 1)) ** (1 / d))
            nbh = np.flatnonzero(dist <= r)
        if near not in nbh:
            nbh = np.append(nbh, near)
        return nbh

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        seg = self.config.resolution * self.max_extent
        tree = Tree(self.space, self.dim)
        tree.add(start)
        cost = np.zeros(1024)
        children: list[list[int]] = [[]]
        goals: list[int] = []
        while not self.stop():
            # as OMPL's RRT*: the goal state is sampled until it is in the tree (then rewiring improves it)
            target = self.sample_or_goal(goal, 0.0 if goals else self.goal_bias)
            near = tree.nearest(target)
            q = self.steer(tree.q[near], target, step)
            if not self.motion_valid(tree.q[near], q):
                continue
            nbh = self._neighbours(tree, q, near, step)
            Q = np.broadcast_to(q, (len(nbh), self.dim))
            through = cost[nbh] + upstream_cost(self.tree, tree.q[nbh], Q, seg)
            parent = -1
            if self.delay_cc:  # cheapest first; the first valid motion wins
                for o in np.argsort(through, kind="stable"):
                    j = int(nbh[o])
                    if j == near or self.motion_valid(tree.q[j], q):
                        parent, c_new = j, float(through[o])
                        break
            else:
                ok = self.motions_valid(tree.q[nbh], Q) | (nbh == near)
                o = int(np.argmin(np.where(ok, through, np.inf)))
                parent, c_new = int(nbh[o]), float(through[o])
            i = tree.add(q, parent)
            if i >= len(cost):
                cost = np.concatenate([cost, np.zeros_like(cost)])
            cost[i] = c_new
            children.append([])
            children[parent].append(i)
            # rewire: neighbours that become cheaper through the new state
            others = nbh[nbh != parent]
            if len(others):
                via = c_new + upstream_cost(self.tree, np.broadcast_to(q, (len(others), self.dim)),
                                            tree.q[others], seg)
                better = via < cost[others] - 1e-12
                if better.any():
                    cand, cvia = others[better], via[better]
                    ok = self.motions_valid(np.broadcast_to(q, (len(cand), self.dim)), tree.q[cand])
                    for j, cj in zip(cand[ok], cvia[ok]):
                        j = int(j)
                        children[int(tree.parent[j])].remove(j)
                        tree.parent[j] = i
                        children[i].append(j)
                        delta = cj - cost[j]
                        stack = [j]
                        while stack:  # the subtree's costs-to-come drop with it
                            k = stack.pop()
                            cost[k] += delta
                            stack.extend(children[k])
            if self.reached(float(self.distance(q, goal))):
                goals.append(i)
        if not goals:
            return None
        best = min(goals, key=lambda g: cost[g])
        self.fos_cost = float(cost[best])
        return self._path(tree, best)


class FOSRRT(_Guided):
    name = "FOSRRT"

    def defaults(self) -> None:
        self.range, self.goal_bias, self.time_step, self.pmd_bias = 0.0, 0.05, 1.0, 1.0

    def setTimeStep(self, value: float) -> None:  # noqa: N802
        self.time_step = self.positive("time_step", value)

    def setPMDBias(self, value: float) -> None:  # noqa: N802
        self.pmd_bias = self.positive("pmd_bias", value, zero_ok=True, most=1.0)

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        tree = Tree(self.space, self.dim)
        tree.add(start)
        rng = self.rng
        while not self.stop():
            if rng.random() < self.pmd_bias:
                to_goal = rng.random() < self.goal_bias
                target = np.array(goal, dtype=float) if to_goal else self.sample()
                near = tree.nearest(target)
                if not to_goal or float(self.distance(tree.q[near], target)) > step:
                    q = fos_steer(self.tree, rng, target, tree.q[near], step, self.time_step)
                else:
                    q = target
            else:
                target = self.sample_or_goal(goal, self.goal_bias)
                near = tree.nearest(target)
                q = self.steer(tree.q[near], target, step)
            if not self.motion_valid(tree.q[near], q):
                continue
            i = tree.add(q, near)
            if self.reached(float(self.distance(q, goal))):
                return self._upstream_path(tree, i)
        return None


class FOSTRRT(_Guided, TRRT):
    """Kautham's TRRT on the synergy alignment cost: our TRRT's parameters, tests and defaults."""

    name = "FOSTRRT"

    def plan(self, start, goal):
        step = self.range if self.range > 0 else RANGE_FRACTION * COST_RANGE_FRACTION * self.max_extent
        self._frontier = self.frontier_threshold if self.frontier_threshold > 0 else 0.01 * self.max_extent
        self._k = self.k_constant if self.k_constant > 0 else _AVERAGE_STATE_COST
        self.temp, self._failed = self.init_temperature, 0
        self._frontier_count = self._nonfrontier_count = 1
        in_box = zos_distance(self.tree, start) < np.finfo(float).eps
        tree = Tree(self.space, self.dim)
        tree.add(start)
        while not self.stop():
            target = self.sample_or_goal(goal, self.goal_bias)
            near = tree.nearest(target)
            d_rand = float(self.distance(tree.q[near], target))
            q = self.steer(tree.q[near], target, step)
            d = min(d_rand, step)
            if not self.motion_valid(tree.q[near], q) or not self.min_expansion_control(d_rand):
                continue
            c = alignment_cost(self.tree, tree.q[near], q) if in_box else zos_distance(self.tree, q) * d
            if not self.transition_test(c, 0.0, d):  # Kautham's test: on the motion's cost slope c / d
                continue
            i = tree.add(q, near)
            if not in_box and c < np.finfo(float).eps * d:  # entered the position synergy's box
                in_box, self.temp = True, self.init_temperature
            if self.reached(float(self.distance(q, goal))):
                path = self._path(tree, i)
                self.fos_cost = float(sum(alignment_cost(self.tree, a, b) for a, b in zip(path[:-1], path[1:])))
                return path
        return None


class FOSVFRRT(_Guided):
    name = "FOSVFRRT"
    MEAN_NORM_SAMPLES = 1000  # Monte Carlo estimate of the field's mean norm, as VF-RRT's

    def defaults(self) -> None:
        self.range, self.goal_bias = 0.0, 0.05
        self.exploration, self.initial_lambda, self.update_freq = 0.25, 1.0, 20
        self.original_extend, self.inefficiency_threshold = True, 1.0

    def setExploration(self, value: float) -> None:  # noqa: N802
        self.exploration = self.positive("exploration", value, zero_ok=True, most=1.0)

    def setInitialLambda(self, value: float) -> None:  # noqa: N802
        self.initial_lambda = self.positive("initial_lambda", value, zero_ok=True)

    def setUpdateFrequency(self, value: int) -> None:  # noqa: N802
        self.update_freq = int(value)

    def setOriginalExtend(self, value: bool) -> None:  # noqa: N802
        self.original_extend = bool(value)

    def setInefficiencyThreshold(self, value: float) -> None:  # noqa: N802
        self.inefficiency_threshold = self.positive("inefficiency_threshold", value, zero_ok=True, most=1.0)

    def plan(self, start, goal):
        # range 0: the validity-checking resolution, as OMPL's and Kautham's VFRRT (a small step)
        step = self.range if self.range > 0 else self.config.resolution * self.max_extent
        field = self.tree.field
        mean_norm = float(np.mean(np.linalg.norm(field(self.space.sample(self.rng, self.MEAN_NORM_SAMPLES)),
                                                 axis=-1)))
        lam, n_step, eff, ineff, inefficiency = self.initial_lambda, 0, 0, 0, 0.0
        tree = Tree(self.space, self.dim)
        tree.add(start)
        rng = self.rng
        while not self.stop():
            biased = rng.random() < self.goal_bias
            target = np.array(goal, dtype=float) if biased else self.sample()
            near = tree.nearest(target)
            qn = tree.q[near]
            d = float(self.distance(qn, target))
            v = (target - qn) / d if d > 0 else np.zeros(self.dim)
            f = field(qn)
            scale = float(np.linalg.norm(f))
            if scale >= np.finfo(np.float32).eps and mean_norm > 0:
                if n_step == self.update_freq:  # the gain follows how efficiently the tree explores
                    lam *= 1.0 - inefficiency + self.exploration
                    eff = ineff = 0
                    inefficiency, n_step = 0.0, 0
                else:
                    n_step += 1
                v = vf_direction(v, f / scale, lam * scale / mean_norm)
            if not self.original_extend and biased and d < step:
                q = target
            else:
                q = qn + step * v
            if not self.motion_valid(qn, q):
                ineff += 1
                continue
            if float(np.min(tree.distances(q))) < step * self.inefficiency_threshold:
                ineff += 1
            else:
                eff += 1
            inefficiency = ineff / (eff + ineff)
            i = tree.add(q, near)
            if self.reached(float(self.distance(q, goal))):
                return self._upstream_path(tree, i)
        return None


__all__ = ["FOSRRT", "FOSRRTstar", "FOSTRRT", "FOSVFRRT"]
