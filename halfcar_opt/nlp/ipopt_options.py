"""The IPOPT options the design NLPs are solved with, and why each is set; a config's
``optimize.ipopt`` goes over them (:class:`~halfcar_opt.nlp.problem.DesignProblem`).
"""

from __future__ import annotations

from typing import Any

#: Our IPOPT defaults. The variables are scaled to O(1) by construction, so IPOPT's own
#: gradient scaling is off; bounds are not relaxed, so a returned design meets its
#: limits exactly rather than to 1e-8 (a static deflection of 0.15000000099 m is not
#: <= 0.15 m). ``expect_infeasible_problem`` lets IPOPT prove an impossible request
#: (``d_max <= 1 mm`` over a 10 cm hump) infeasible in ~25 iterations instead of running
#: to ``max_iter``; on feasible problems it costs a few iterations at most.
#: ``mumps_mem_percent`` (IPOPT's default 1000: ten times the workspace MUMPS predicts)
#: is 100: the factorisation is the same, but a KKT matrix of the main job's size spent
#: about a fifth of its factorising time in the kernel, faulting in the untouched extra
#: pages anew every iteration (0.26 of 1.39 s on one sweep point); a workspace that runs
#: short is enlarged by IPOPT and the matrix factorised again. ``mumps_pivot_order`` 0
#: (approximate minimum degree) instead of IPOPT's automatic choice: the same pivots'
#: quality on our banded shooting KKT matrices, a cheaper symbolic analysis and less
#: fill. On configs/avalon_loadcases.yaml (89k variables) the refined solve's analysis
#: took 2.5 s with the automatic order and 0.27 s with AMD (its solve 5.1 -> 2.6 s), the
#: first solve's linear algebra 4.7 -> 3.7 s; on the main job's sweep 5 % less time an
#: iteration; on the ride study no change.
DEFAULT_IPOPT: dict[str, Any] = {
    "tol": 1e-9, "constr_viol_tol": 1e-9, "max_iter": 500, "print_level": 0, "sb": "yes",
    "linear_solver": "mumps", "mu_strategy": "adaptive", "nlp_scaling_method": "none",
    "bound_relax_factor": 0.0, "expect_infeasible_problem": "yes", "mumps_mem_percent": 100,
    "mumps_pivot_order": 0,
}
#: Added where the car has parts that switch. On the NLP's fixed grid a switch inside a
#: step makes ``J(p)`` ripple at the size of the grid's error there (~1e-5): IPOPT may
#: crawl on the ripples for hundreds of iterations without its 1e-9. These options stop
#: it once it has stayed within 1e-6 of optimality for 8 iterations, with the limits
#: still met to 1e-9 (the optimum is then as good as the grid can tell).
ROUGH_IPOPT: dict[str, Any] = {
    "acceptable_tol": 1e-6, "acceptable_iter": 8, "acceptable_constr_viol_tol": 1e-9,
    "acceptable_compl_inf_tol": 1e-6, "acceptable_dual_inf_tol": 1e-4,
}
#: Added for a warm start from a neighbouring solution: start from its primal-dual point
#: instead of pushing it back into the interior. The small ``mu_init`` serves a config
#: that chooses ``mu_strategy: monotone`` (IPOPT reads it only then); our adaptive
#: strategy picks its first barrier parameter from the warm point itself.
WARM_IPOPT: dict[str, Any] = {
    "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-6,
}
#: The line search of a warm start (unless the config chooses one). IPOPT's filter jams
#: on a warm point that breaks a moved limit slightly: on configs/avalon.yaml's sweep a
#: point 1.2e-4 outside its new limit took 51 iterations, each cut to a step of 2^-7 by
#: the filter, where the Chen-Goldfarb penalty function takes 7 (the sweep's 25 points
#: 309 -> 247 iterations, the same front to 3e-9). IPOPT supports only the filter
#: officially: a warm solve that fails with this one is solved again with the filter.
WARM_LINE_SEARCH: dict[str, Any] = {"line_search_method": "cg-penalty"}
