"""Benchmark of the start of an MPC step (issue 18: <= 30 us at Van der Pol N = 20).

The start is everything ``ActiveSetSQP.step`` does before its SQP iteration: the check of
the measured state, the shift of the stored solution by one stage (2.84)-(2.86) with the
new last stage's model step and terminal co-state, and then

* InPA-SQP: the neighboring-extremal correction of the shifted solution (Theorem 2.1.2,
  its step length limited by the linearised non-working constraints, 2.1.5) with the
  model's constraint values at the shifted point -- for a generated model all of it in
  one compiled kernel call (``compiled/ne_kernels.ne_correction``, which moves the rows,
  calls the model's shift entry point for the new last stage's model step, terminal
  gradient and the constraint values, and makes the correction);
* ActiveSetSQP: the rollout of the shifted inputs from the measured state and the
  comparison of the two ℓ1 merits (``engine/mpc_start.rollout``).

For each loop problem (bench/_nmpc_problems.py: Van der Pol at N = 20, 100, 1000, the
cart-pole at N = 30) the closed loop runs as in the loop bench; at every step the start is
timed on its own (the minimum of repeated calls from the same stored solution, which the
start never writes), so ``median_s``/``p95_s`` are over the loop's steps.  The note gives
the model's share (its evaluations timed alone at one step: for InPA-SQP the driver the
start's kernel calls by address, as one call from Python (``CompiledModel.shift_values``),
which the target excludes, and for comparison the four calls it replaces -- the shift's
model step and terminal gradient, the constraint values of the ratio test; for
ActiveSetSQP the shift's two calls and its rollout and merits) and the loop's median step
time.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bench._nmpc_problems import cart_pole, van_der_pol
from bench._nmpc_warm import warm_kernels
from bench._timing import fastest
from controllers.nmpc import ActiveSetSQP, InPASQP, compiled
from controllers.nmpc.engine.iterate import model_step


@compiled.pinned
def _start(solver: ActiveSetSQP, x: np.ndarray) -> Any:
    """What ``step`` does before ``_run`` (from the stored solution, which it leaves)."""
    x0 = solver.ocp.check_state(x, "x_measured")
    return solver._start_step(x0, solver._last_iterate, True)


@compiled.pinned
def _model_parts(solver: ActiveSetSQP, x: np.ndarray, n: int) -> dict[str, float]:
    """Seconds of the model evaluations of one start, each timed alone."""
    ocp, last, m = solver.ocp, solver._last_iterate, solver.ocp.model
    it, _ = _start(solver, x)
    X = model_step(ocp, last.x[-1], last.u[-1])
    Xs = it.x.copy()  # (shift_values writes its last row)
    parts = {"shift": lambda: (model_step(ocp, last.x[-1], last.u[-1]), m.terminal_full(X)),
             "constraints": lambda: (m.stage_constraints(it.x[:-1], it.u) if ocp.nc else None,
                                     m.state_values(it.x) if ocp.ncs else None),
             "fused": lambda: m.shift_values(Xs, it.u),
             "rollout": lambda: (ocp.simulate(x, it.u), ocp.merit_parts(it.x, it.u, x),
                                 ocp.merit_parts(it.x, it.u, x))}
    return {k: fastest(f, n) for k, f in parts.items()}


def _loop(problem: Any, cls: type, steps: int, reps: int) -> dict[str, Any]:
    ocp = problem.ocp()
    warm_kernels(ocp)
    solver = cls(ocp, tol=1e-8, max_iter=500, raise_on_failure=False,
                 initialization=problem.initialization, **problem.options)
    res = solver.solve(problem.x0, max_iter=3000)
    x, u = problem.x0.copy(), res.u[0]
    starts, steps_s, qps, ok = [], [], 0, True
    for k in range(steps):
        x = problem.plant(x, u) + problem.kicks.get(k, 0.0)
        starts.append(fastest(lambda: _start(solver, x), reps))
        if k == steps // 2:
            model = _model_parts(solver, x, 5 * reps)
        t = time.perf_counter()
        res = solver.step(x)
        steps_s.append(time.perf_counter() - t)
        u, qps, ok = res.u[0], qps + res.iterations, ok and res.converged
    return {"starts": np.array(starts), "steps": np.array(steps_s), "qps": qps, "ok": ok,
            "model": model}


def run(quick: bool = False) -> list[dict[str, Any]]:
    """The benchmark rows (see the module docstring).

    Parameters
    ----------
    quick
        Fewer steps and repeats, and no N = 1000 rows.

    Returns
    -------
    list
        One row per problem and solver.
    """
    steps, reps = (20, 5) if quick else (60, 15)
    problems = [("Van der Pol N=20", van_der_pol(N=20)), ("Van der Pol N=100", van_der_pol(N=100)),
                ("cart-pole N=30", cart_pole(N=30))]
    if not quick:
        problems.insert(2, ("Van der Pol N=1000", van_der_pol(N=1000)))
    rows = []
    for name, problem in problems:
        for cls, label in ((InPASQP, "InPA-SQP"), (ActiveSetSQP, "ActiveSetSQP")):
            r = _loop(problem, cls, steps, reps)
            t, us = r["starts"], {k: v * 1e6 for k, v in r["model"].items()}
            med = float(np.median(t)) * 1e6
            if cls is InPASQP:
                what = (f"model: x(N), Phi_x and the ratio-test constraint values inside "
                        f"the start's one kernel call (by the shift entry point; called "
                        f"from Python, CompiledModel.shift_values, {us['fused']:.1f} us), as "
                        f"four "
                        f"calls {us['shift'] + us['constraints']:.1f} us (shift's f and "
                        f"Phi_x {us['shift']:.1f}, constraint values "
                        f"{us['constraints']:.1f}); start without the model call "
                        f"{med - us['fused']:.1f} us (target <= 30 at N = 20)")
            else:
                what = (f"model: shift's f and Phi_x {us['shift']:.1f} us, rollout and two "
                        f"merits {us['rollout']:.1f} us")
            rows.append({"case": f"MPC step start, {name}", "library": f"robustsets ({label})",
                         "median_s": med * 1e-6, "p95_s": float(np.percentile(t, 95)),
                         "ok": r["ok"],
                         "note": (f"{what}; whole step median "
                                  f"{np.median(r['steps']) * 1e6:.0f} us, "
                                  f"{r['qps'] / len(t):.2f} QP solves per step")})
    return rows


if __name__ == "__main__":
    for row in run(quick=True):
        print(row)
