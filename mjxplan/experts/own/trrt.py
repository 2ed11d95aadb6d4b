"""TRRT, Transition-based RRT (our implementation of OMPL's geometric::TRRT, the version Kautham uses).

RRT on a cost map: a checked, collision-free extension near -> new is kept
only if it passes
  * minimum expansion control: an extension shorter than `frontier_threshold`
    (default 1% of the maximum extent) refines explored space; at most
    `frontierNodeRatio` such nodes per frontier node are accepted;
  * the transition test (Metropolis criterion): a move to a state of no higher
    cost is always accepted; an uphill one with probability
    exp(-slope / (k_constant * T)), slope = cost rise / distance. Each
    acceptance cools T by `temp_change_factor` (down to `min_temperature`);
    after `max_states_failed` consecutive rejections T is heated by it.
Parameters and defaults as OMPL's TRRT that Kautham's omplTRRT sets: range
(0: 0.2 * 0.1 * the maximum extent, OMPL's COST_MAX_MOTION_LENGTH fraction),
goal_bias 0.05, max_states_failed 10, temp_change_factor 2, min_temperature
1e-9, init_temperature 1e-5, frontier_threshold 0 (auto), frontierNodeRatio
0.1, k_constant 0 (auto: the mean state cost of 1000 uniform samples).

The cost map is `state_cost(q) -> float`, constant 0 by default (mjxplan
scenes carry no cost map; Kautham's potential files are not read). On a
constant map every transition test passes and TRRT is RRT with minimum
expansion control. Set `planner.state_cost` for another map.
"""
from __future__ import annotations

import math

import numpy as np

from .base import RANGE_FRACTION, OwnPlanner, Tree

COST_RANGE_FRACTION = 0.1  # OMPL's magic::COST_MAX_MOTION_LENGTH_AS_SPACE_EXTENT_FRACTION
TEST_STATE_COUNT = 1000  # OMPL's magic::TEST_STATE_COUNT (k_constant's samples)


class TRRT(OwnPlanner):
    name = "TRRT"

    def defaults(self) -> None:
        self.range, self.goal_bias = 0.0, 0.05
        self.max_states_failed, self.temp_change_factor = 10, 2.0
        self.min_temperature, self.init_temperature = 10e-10, 10e-6
        self.frontier_threshold, self.frontier_node_ratio, self.k_constant = 0.0, 0.1, 0.0
        self.state_cost = lambda q: 0.0
        self.temp = self.init_temperature

    # OMPL's setters (their names are the parameters)
    def setRange(self, value: float) -> None:  # noqa: N802
        self.range = self.positive("range", value, zero_ok=True)

    def setGoalBias(self, value: float) -> None:  # noqa: N802
        self.goal_bias = self.positive("goal_bias", value, zero_ok=True, most=1.0)

    def setMaxStatesFailed(self, value: int) -> None:  # noqa: N802
        self.max_states_failed = int(value)

    def setTempChangeFactor(self, value: float) -> None:  # noqa: N802
        self.temp_change_factor = self.positive("temp_change_factor", value)

    def setMinTemperature(self, value: float) -> None:  # noqa: N802
        self.min_temperature = self.positive("min_temperature", value, zero_ok=True)

    def setInitTemperature(self, value: float) -> None:  # noqa: N802
        self.init_temperature = self.positive("init_temperature", value)

    def setFrontierThreshold(self, value: float) -> None:  # noqa: N802
        self.frontier_threshold = self.positive("frontier_threshold", value, zero_ok=True)

    def setFrontierNodeRatio(self, value: float) -> None:  # noqa: N802
        self.frontier_node_ratio = self.positive("frontierNodeRatio", value, zero_ok=True)

    def setKConstant(self, value: float) -> None:  # noqa: N802
        self.k_constant = self.positive("k_constant", value, zero_ok=True)

    # -- the two tests ---------------------------------------------------------------
    def transition_test(self, child_cost: float, parent_cost: float, distance: float) -> bool:
        if child_cost <= parent_cost:
            return True
        slope = (child_cost - parent_cost) / max(distance, 1e-300)
        scale = self._k * self.temp
        p = math.exp(-slope / scale) if scale > 0 else 0.0
        if self.rng.random() <= p:
            if self.temp > self.min_temperature:
                self.temp = max(self.temp / self.temp_change_factor, self.min_temperature)
            self._failed = 0
            return True
        if self._failed >= self.max_states_failed:
            self.temp *= self.temp_change_factor
            self._failed = 0
        else:
            self._failed += 1
        return False

    def min_expansion_control(self, sample_distance: float) -> bool:
        if sample_distance > self._frontier:
            self._frontier_count += 1
            return True
        if self._nonfrontier_count / self._frontier_count > self.frontier_node_ratio:
            self._failed += 1  # so that the temperature rises faster
            return False
        self._nonfrontier_count += 1
        return True

    def plan(self, start, goal):
        step = self.range if self.range > 0 else RANGE_FRACTION * COST_RANGE_FRACTION * self.max_extent
        self._frontier = self.frontier_threshold if self.frontier_threshold > 0 else 0.01 * self.max_extent
        if self.k_constant > 0:
            self._k = self.k_constant
        else:
            self._k = float(np.mean([self.state_cost(q) for q in self.space.sample(self.rng, TEST_STATE_COUNT)]))
        self.temp, self._failed = self.init_temperature, 0
        self._frontier_count = self._nonfrontier_count = 1
        tree = self.tree = Tree(self.space, self.dim)
        cost = [float(self.state_cost(start))]
        tree.add(start)
        while not self.stop():
            target = self.sample_or_goal(goal, self.goal_bias)
            near = tree.nearest(target)
            d = float(self.distance(tree.q[near], target))
            new = self.steer(tree.q[near], target, step)
            if not self.motion_valid(tree.q[near], new):
                continue
            if not self.min_expansion_control(d):
                continue
            c = float(self.state_cost(new))
            if not self.transition_test(c, cost[near], min(d, step)):
                continue
            i = tree.add(new, near)
            cost.append(c)
            if self.reached(float(self.distance(new, goal))):
                return [tree.q[j] for j in tree.path_to(i)]
        return None
