"""Planners: each takes a :class:`~hybrid_opt.problem.Problem` and returns a
:class:`~hybrid_opt.results.PlanResult` (a status and a reason, never None).

The registry :data:`PLANNERS` names them (nominal, greedy, optimal, optimal_fast); the end
poses are checked first (:func:`check_endpoints`), with proofs over every Delta.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_endpoints": ["EndpointReport", "check_endpoint", "check_endpoints", "scalar_verdict"],
        "_greedy": ["GreedySpline", "plan_greedy", "smoothed_greedy_path", "timed_greedy_path"],
        "_nominal": ["nominal_path", "plan_nominal"],
        "_optimal": ["plan_optimal"],
        "_registry": ["PLANNERS", "Planner", "UnknownMethodError", "methods_for"],
    },
)
