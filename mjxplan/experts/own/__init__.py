"""Our own implementations of OMPL geometric planners the ompl 2.0 wheel does not construct.

LazyRRT, TRRT, EST, SBL and pRRT, each a plain Python class on `base.OwnPlanner`
(numpy states, the expert's FastValidity checks), written after OMPL's
published algorithms and parameter names; they are not OMPL's code. Each is
registered in `experts.ompl_planners.PLANNERS` with `impl="module:Class"`,
and `make_expert` builds it for `ExpertConfig(planner="LazyRRT")`.
"""
