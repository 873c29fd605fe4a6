"""A study's optimum: the solve, the accuracy check that refines the step, the result.

One refinement loop for every study, whatever its number of scenarios: the optimum is
checked on half of each scenario's step; each scenario with ``dt: auto`` whose check
misses ``tol`` gets the step its error predicts (:func:`refined_step`) and the problem is
solved again from the optimum (at most :data:`MAX_REFINEMENTS` times per scenario).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from halfcar_opt.nlp.problem import DesignProblem, Solution
from halfcar_opt.nlp.sensitivity import sensitivities
from halfcar_opt.numerics.accuracy import LADDER, SAFETY, SHRINK, StepReport
from halfcar_opt.study.results import Optimization, design_run
from halfcar_opt.study.study import Study

#: Grid refinements after an optimum fails the accuracy check.
MAX_REFINEMENTS = 3
#: The order a refinement predicts with: a sampled peak's error, and a switch inside a
#: fixed step of the NLP (measured 1.3-2.5 between 5 and 1.25 ms on the load cases),
#: converge at about second order.
REFINE_ORDER = 2


def refined_step(r: StepReport) -> float:
    """The step for a scenario whose optimum missed ``tol`` on ``r.dt``: the ladder's
    coarsest rung below ``r.dt`` and below ``r.dt (SAFETY tol / err)^(1/REFINE_ORDER)``,
    ``err`` the larger of its discretisation error and (where the NLP's grid, a switch
    inside a step, is the larger part of it) its NLP-vs-exact difference. A miss costs a
    whole solve, so the prediction aims at ``SAFETY tol`` and takes second order; where
    no rung is finer, half the step."""
    parts = r.smoothing_parts
    grid = parts.get("grid", 0.0) >= parts.get("width", 0.0)
    err = max(r.worst, r.smoothing_worst if grid else 0.0)
    guess = r.dt * (SAFETY * r.tol / err) ** (1 / REFINE_ORDER) if err > r.tol else r.dt / 2
    finer = [s for s in LADDER if s < r.dt * (1 - 1e-9)]
    return next((s for s in finer if s <= guess), finer[-1]) if finer else r.dt / 2
#: Shrinks of the parts' smoothing width after the optimum's smoothing check fails.
MAX_SHRINKS = 3


def problem_size(prob: DesignProblem) -> dict:
    """The NLP's size: variables, rows, and per scenario its shooting intervals."""
    return {"variables": prob.n_var, "constraints": prob.n_con, "blocks": len(prob.blocks),
            "scenarios": {b.name: {"shooting_intervals": b.K, "steps_per_interval": b.steps,
                                   "rk4_steps": b.grid.N,
                                   "intervals_with_peak_rows": len(b.full)}
                          for b in prob.blocks}}


def _sensitivity(study: Study, sol: Solution) -> dict | None:
    """The optimum's sensitivities, or ``None`` with a warning where the KKT system at
    the solution is singular (a degenerate active set: the optimum is not a smooth
    function of the numbers there)."""
    try:
        return sensitivities(study.problem(), sol, study.cfg, study.cfg.optimize.weights,
                             study.baseline().metrics)
    except RuntimeError as exc:
        study.warn(f"no sensitivities: the KKT system at the optimum is singular "
                   f"({str(exc).splitlines()[-1][:80]})")
        return None


def solve(study: Study, sensitivity: bool = True,
          phase: Callable[[str], None] | None = None,
          refined: Callable[[Study], None] | None = None) -> tuple[Optimization, Study]:
    """Solve ``study``'s design problem, refine its steps until the optimum meets ``tol``
    and re-simulate the result in every scenario (the forward simulator is the judge).

    A failed solve does not raise: :attr:`Optimization.success` is ``False`` and
    ``status`` says why. With ``sensitivity`` the optimum's derivatives with respect to
    the config's numbers and its active limits come too.

    ``phase`` (optional) is told each phase as it starts: solving, checking the step,
    refining, simulating, sensitivities. ``refined`` (optional) is handed each
    refinement's study as it is built, before its optimum is solved: the grids the result
    is on unless its check refines again (a command starts its sweep there).

    Returns the result and the study it was solved on (refined, if its step was).
    """
    say = phase or (lambda _: None)
    say("building and solving the NLP")
    sol = study.optimize()
    say("checking the optimum on half the step")
    reports = study.estimate_error(sol.design, "optimum")
    study.check_smoothing(sol)
    while sol.success:
        # the NLP's error at the optimum has two parts besides the step's own: the
        # smoothing width (shrink it) and a switch inside one of its steps (refine them)
        coarse = {n: r for n, r in reports.items()
                  if r.auto and r.refinements < MAX_REFINEMENTS and (
                      r.worst > r.tol or (r.smoothing_worst > r.tol and r.smoothing_parts[
                          "grid"] >= r.smoothing_parts["width"]))}
        sharp = {n: r for n, r in reports.items() if r.delta is not None
                 and r.smoothing_parts.get("width", 0.0) > r.tol / 2
                 and r.shrinks < MAX_SHRINKS}
        if not coarse and not sharp:
            break
        steps = {n: dataclasses.replace(
            r, dt=refined_step(r) if n in coarse else r.dt,
            refinements=r.refinements + (n in coarse),
            delta=r.delta / SHRINK if n in sharp else r.delta, shrinks=r.shrinks + (n in sharp))
            for n, r in reports.items()}
        say("refining: " + ", ".join(
            f"{n}" + (f" dt {r.dt * 1e3:g} ms" if n in coarse else "")
            + (f" width {r.delta:.0e}" if n in sharp else "")
            for n, r in steps.items() if n in coarse or n in sharp)
            + " (the optimum missed tol)")
        solved = study.problem()  # the problem ``sol`` solved (screened rows and all)
        study = Study(study.cfg, study.threads, steps=steps, progress=study.progress)
        if refined is not None:
            refined(study)
        sol = study.optimize(warm=(solved, sol))  # from the previous optimum, primal-dual
        reports = study.estimate_error(sol.design, "optimum")
        study.check_smoothing(sol)
    say("simulating the optimum")
    opt = study.evaluate(sol.design)
    if sensitivity and sol.success:
        say("sensitivities from the KKT system")
    sens = _sensitivity(study, sol) if sensitivity and sol.success else None
    return Optimization(
        config=study.cfg, relative=study.relative,
        baseline=design_run(study, study.baseline()), optimum=design_run(study, opt),
        success=sol.success, status=sol.status, active=sol.active,
        violated=study.violations(opt), solution=sol, sensitivity=sens,
        problem=problem_size(study.problem()), warnings=list(study.warnings)), study
