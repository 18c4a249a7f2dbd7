"""Benchmark of the MPC step that needs no QP (issue 18: target <= 30 µs).

A step whose neighboring-extremal correction (2.84)-(2.86) already satisfies the KKT test
solves no QP: shift, NE correction, one linearisation, the KKT test, the result.  Two
loops of such steps:

* a linear-quadratic problem whose terminal weight is the discrete Riccati solution
  (3 states, 2 inputs, N = 20): the shifted solution plus its NE correction is the next
  optimum (the LQR rollout), so every step of a perturbed loop solves no QP;
* the DC/DC converter (overload scenario, 150 µs sampling) at its steady state, the
  steps of the case's loop that solve no QP.

``median_s``/``p95_s`` are over the steps of the loop, each step's time the minimum over
repeated identical loops.  The note splits one step into its parts (each the minimum of
many calls at one iterate): the model's evaluations (the linearisation, and the one call
of the start that makes the shift's model step and terminal gradient and the constraint
values of the NE ratio test) and the engine's
part (everything else), so the row shows which layer holds the time.  ``ok``: every timed
step converged with 0 QP solves.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.linalg import solve_discrete_are

from bench._nmpc_warm import warm_kernels
from bench._timing import fastest
from controllers.nmpc import InPASQP, OptimalControlProblem, compiled
from controllers.nmpc.engine import sqp as sqp_module
from controllers.nmpc.engine.mpc_start import shifted_start

A = np.array([[1.05, 0.1, 0.0], [0.0, 0.98, 0.1], [0.02, 0.0, 0.9]])
B = np.array([[0.0, 0.1], [0.1, 0.0], [0.05, 0.08]])
Q = np.diag([1.0, 0.5, 2.0])
R = np.diag([0.3, 0.7])


def _lq_problem(N: int) -> OptimalControlProblem:
    P = solve_discrete_are(A, B, Q, R)
    return OptimalControlProblem(
        3, 2, N, lambda x, u: A @ x + B @ u, lambda x, u: x @ Q @ x + u @ R @ u,
        lambda x: x @ P @ x)



def _parts(solver: InPASQP, x: np.ndarray, n: int) -> dict[str, float]:
    """Seconds of the parts of one no-QP step at the solver's stored solution (minimum of
    ``n`` calls each; the calls do not change the stored solution)."""
    ocp, last = solver.ocp, solver._last_iterate
    assert last is not None
    it = shifted_start(solver, last)
    m = ocp.model
    parts = {
        "step": lambda: _restore_after(solver, lambda: solver.step(x)),
        # what step runs before its iteration: the shift and the NE correction (one
        # kernel call, which makes the model evaluations by the model's shift entry
        # point, on the compiled path with a generated model)
        "start": lambda: solver._start_step(x, last, True),
        "model.linearize": lambda: ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub,
                                                 second_order=False),
        # the start's model evaluations: x(N), Phi_x and the NE ratio test's constraint
        # values, here as the one driver call from Python that the start's kernel makes
        # by address (CompiledModel.shift_values, on a copy: it writes the last state)
        "model.shift": lambda: m.shift_values(it.x.copy(), it.u),
    }

    @compiled.pinned
    def run() -> dict[str, float]:
        return {k: fastest(f, n) for k, f in parts.items()}

    return run()


def _restore_after(solver: InPASQP, f: Any) -> Any:
    """Run ``f`` (a step) and put the solver's stored solution back, so that every call
    times the same step."""
    saved = (solver._last_iterate, solver._last_fac, solver.last_result)
    try:
        return f()
    finally:
        solver._last_iterate, solver._last_fac, solver.last_result = saved


def _note(p: dict[str, float], qps: int) -> str:
    us = {k: v * 1e6 for k, v in p.items()}
    model = us["model.linearize"] + us["model.shift"]
    return (f"one step {us['step']:.0f} us = model {model:.0f} us (linearize "
            f"{us['model.linearize']:.0f}, the shift's x(N), Phi_x and NE ratio-test "
            f"constraints {us['model.shift']:.0f}, inside the start's kernel call) + engine "
            f"{us['step'] - model:.0f} us (shift and NE correction "
            f"{us['start'] - us['model.shift']:.0f}, KKT test, result); "
            f"{qps} QP solves in the timed steps; target <= 30 us")


def _lq_loop(quick: bool) -> dict[str, Any]:
    ocp = _lq_problem(20)
    warm_kernels(ocp)
    steps, reps = (100, 2) if quick else (300, 5)
    times = np.full(steps, np.inf)
    qps = 0
    solver = InPASQP(ocp, tol=1e-9)
    for _ in range(reps):
        solver.reset()
        res = solver.solve(np.array([1.0, -0.5, 0.3]))
        rng = np.random.default_rng(0)
        x = res.x[1].copy()
        for k in range(steps):
            xm = x + 1e-3 * rng.standard_normal(3)
            t = time.perf_counter()
            res = solver.step(xm)
            times[k] = min(times[k], time.perf_counter() - t)
            qps += res.iterations + (not res.converged)
            x = res.x[1] if np.abs(res.x[1]).max() > 1e-3 else np.array([0.4, -0.3, 0.2])
    parts = _parts(solver, res.x[1].copy(), 500 if quick else 3000)
    return {"times": times, "qps": qps, "parts": parts}


def _dcdc_loop(quick: bool) -> dict[str, Any]:
    from cases import dcdc_converter as dc

    s = replace(dc.SCENARIOS["3.7"], sampling="150us", duration=20e-3,
                load_steps=((0.0, 6.4), (5e-3, 1.6)))
    warm_kernels(dc.make_ocp(s)[0])
    solvers: list[tuple[Any, tuple[Any, Any, np.ndarray]]] = []
    times: list[list[float]] = []
    iters: list[list[int]] = []
    real = sqp_module.ActiveSetSQP.step

    def step(self: Any, *a: Any, **k: Any) -> Any:
        before = (self._last_iterate.copy(), self._last_fac, np.array(a[0], float))
        t = time.perf_counter()
        r = real(self, *a, **k)
        times[-1].append(time.perf_counter() - t)
        iters[-1].append(r.iterations + (not r.converged))
        if iters[-1][-1] == 0:  # (the stored solution's buffers change at the next step)
            solvers[:] = [(self, before)]
        return r

    sqp_module.ActiveSetSQP.step = step  # type: ignore[method-assign]
    try:
        times.append([])
        iters.append([])
        dc.simulate(replace(s, duration=10 * dc.SAMPLING["150us"]), "inpa")  # untimed
        for _ in range(2 if quick else 4):
            times.append([])
            iters.append([])
            dc.simulate(s, "inpa")
    finally:
        sqp_module.ActiveSetSQP.step = real  # type: ignore[method-assign]
    t = np.min(np.array(times[1:]), axis=0)
    q = np.array(iters[1])
    solver, (last, fac, x) = solvers[-1]  # the state before the loop's last no-QP step
    solver._last_iterate, solver._last_fac = last, fac
    return {"times": t[q == 0], "qps": int(np.array(iters[1:])[:, q == 0].sum()),
            "parts": _parts(solver, x, 500 if quick else 3000), "share": (q == 0).mean()}


def run(quick: bool = False) -> list[dict[str, Any]]:
    """The benchmark rows (see the module docstring).

    Parameters
    ----------
    quick
        Fewer steps and repeats.

    Returns
    -------
    list
        One row per loop.
    """
    rows = []
    for case, loop in (("no-QP MPC step, LQ with Riccati terminal weight, N=20", _lq_loop),
                       ("no-QP MPC step, DC/DC overload 150us (steady state)", _dcdc_loop)):
        r = loop(quick)
        t = np.asarray(r["times"])
        note = _note(r["parts"], r["qps"])
        if "share" in r:
            note += f"; {100 * r['share']:.0f} % of the loop's steps solve no QP"
        rows.append({"case": case, "library": "robustsets (InPA-SQP)",
                     "median_s": float(np.median(t)), "p95_s": float(np.percentile(t, 95)),
                     "ok": r["qps"] == 0 and len(t) > 0, "note": note})
    return rows


if __name__ == "__main__":
    for row in run(quick=True):
        print(row)
