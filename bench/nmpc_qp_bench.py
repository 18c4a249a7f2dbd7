"""Benchmark of one QP solve inside an MPC step (issue 18: target <= 50 µs per QP).

``ActiveSetSQP._qp`` is one QP (2.75)/(2.79) of an SQP iteration: the QP data
(``_qp_data``: the multiplier-free gradients and the EQP), the working-set loop
(``solve_qp``) with the compiled exchange phase, and the result objects.  Each loop below
runs once with every ``_qp`` call recorded (the linearisation and iterate copied); then
each recorded QP is solved again ``repeats`` times and its time is the minimum, so that
the machine's noise and the model layer's lazy Hessian evaluation (done in the loop's
first call) stay out.  ``median_s``/``p95_s`` are over the recorded QPs; the note gives
the number of QPs, the working-set solves per QP, and the median of the QPs with one
solve, and the QPs that reach the primal phase (after the exchange phase ends: the
DC/DC loop's slowest steps).  ``ok``: every repeated QP ends as in the loop (status,
solves, working sets, δx and δu bitwise).

Loops: Van der Pol N = 20 (the loop bench's problem, InPA-SQP, 60 steps), the DC/DC
converter's overload scenario at 150 µs (N = 10, InPA-SQP), the pendulum case at N = 20
(InPA-SQP, 60 steps), and warm re-solves of the bench pendulum at N = 20 and N = 100
from perturbed states (the growth with N).
"""

from __future__ import annotations

import copy
import time
from dataclasses import replace
from typing import Any

import numpy as np

from bench._nmpc_warm import warm_kernels
from controllers.nmpc import InPASQP, compiled
from controllers.nmpc.engine import active_set
from controllers.nmpc.engine import sqp as sqp_module


class _Recorder:
    """Records every ``ActiveSetSQP._qp`` call of a loop (arguments copied) with its end."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []
        self._real = sqp_module.ActiveSetSQP._qp

    def __enter__(self) -> _Recorder:
        real, calls = self._real, self.calls

        def qp(solver: Any, lin: Any, it: Any, x0: np.ndarray, budget: int) -> Any:
            out = real(solver, lin, it, x0, budget)
            calls.append((solver, copy.deepcopy(lin), copy.deepcopy(it), np.array(x0), budget,
                          _end(out)))
            return out

        sqp_module.ActiveSetSQP._qp = qp  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: Any) -> None:
        sqp_module.ActiveSetSQP._qp = self._real  # type: ignore[method-assign]


def _end(out: Any) -> tuple[Any, ...]:
    sol = out.sol
    return (out.status, out.solves, out.work.Wc.tobytes(), out.work.Wb.tobytes(),
            None if sol is None else sol.dx.tobytes(), None if sol is None else sol.du.tobytes())


def _replay(calls: list[tuple[Any, ...]], repeats: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Seconds per QP (minimum of ``repeats``), solves per QP, whether the QP reached the
    primal phase (its first run), and whether every repeat ended as in the loop."""
    times, solves, primal, same = [], [], [], True
    entered: list[bool] = []
    real_primal = active_set._primal_phase

    def spy(*args: Any) -> Any:
        entered.append(True)
        return real_primal(*args)

    @compiled.pinned
    def one(solver: Any, lin: Any, it: Any, x0: np.ndarray, budget: int) -> Any:
        return solver._qp(lin, it, x0, budget)

    for solver, lin, it, x0, budget, end in calls:
        entered.clear()
        active_set._primal_phase = spy  # (one untimed run tells the phase)
        try:
            same = same and _end(one(solver, lin, it, x0, budget)) == end
        finally:
            active_set._primal_phase = real_primal
        primal.append(bool(entered))
        best = np.inf
        for _ in range(repeats):
            t = time.perf_counter()
            out = one(solver, lin, it, x0, budget)
            best = min(best, time.perf_counter() - t)
            same = same and _end(out) == end
            del out
        times.append(best)
        solves.append(end[1])
    return np.array(times), np.array(solves), np.array(primal, bool), same


def _van_der_pol(steps: int) -> None:
    from bench._nmpc_problems import van_der_pol

    p = van_der_pol()
    ocp = p.ocp()
    warm_kernels(ocp)
    s = InPASQP(ocp, tol=1e-8, max_iter=500, raise_on_failure=False,
                initialization=p.initialization, **p.options)
    u = s.solve(p.x0).u[0]
    x = p.x0.copy()
    for k in range(steps):
        x = p.plant(x, u) + p.kicks.get(k, 0.0)
        u = s.step(x).u[0]


def _dcdc(quick: bool) -> None:
    from cases import dcdc_converter as dc

    sc = replace(dc.SCENARIOS["3.7"], sampling="150us", duration=10e-3 if quick else 20e-3,
                 load_steps=((0.0, 6.4), (5e-3, 1.6)))
    warm_kernels(dc.make_ocp(sc)[0])
    dc.simulate(sc, "inpa")


def _pendulum_case(steps: int) -> None:
    from cases import inverted_pendulum as ip

    st = ip.PendulumSetup(N=20, steps=steps)
    ocp = ip.make_ocp(st)
    warm_kernels(ocp)
    ip.simulate(st, "inpa", ocp)


def _pendulum_resolves(N: int) -> None:
    from bench.nmpc_bench import pendulum_ocp

    ocp = pendulum_ocp(10).with_horizon(N)
    warm_kernels(ocp)
    s = InPASQP(ocp, tol=1e-8, max_iter=400, raise_on_failure=False)
    x0 = np.array([np.pi - 0.2, 0.0, 0.1, 0.0])
    r = s.solve(x0)
    for d in (0.01, 0.02, -0.01):
        s.solve(x0 + d, warm_start=r)


def run(quick: bool = False) -> list[dict[str, Any]]:
    """The benchmark rows (see the module docstring).

    Parameters
    ----------
    quick
        Shorter loops and fewer repeats.

    Returns
    -------
    list
        One row per loop.
    """
    steps, repeats = (30, 5) if quick else (60, 20)
    loops = [("Van der Pol N=20 (InPA-SQP loop)", lambda: _van_der_pol(steps)),
             ("DC/DC overload 150us N=10 (InPA-SQP loop)", lambda: _dcdc(quick)),
             ("pendulum case N=20 (InPA-SQP loop)", lambda: _pendulum_case(steps)),
             ("pendulum N=20 (warm re-solves)", lambda: _pendulum_resolves(20)),
             ("pendulum N=100 (warm re-solves)", lambda: _pendulum_resolves(100))]
    rows = []
    for name, loop in loops:
        with _Recorder() as rec:
            loop()
        t, solves, primal, same = _replay(rec.calls, repeats)
        one = t[solves == 1]
        note = f"{t.size} QPs, {solves.mean():.2f} working-set solves per QP"
        if one.size:
            note += f"; QPs with one solve: median {np.median(one) * 1e6:.1f} us"
        if primal.any():
            note += (f"; {int(primal.sum())} reach the primal phase: median "
                     f"{np.median(t[primal]) * 1e6:.1f} us, "
                     f"{solves[primal].mean():.2f} solves")
        rows.append({
            "case": f"time per QP (ActiveSetSQP._qp), {name}", "library": "controllers",
            "median_s": float(np.median(t)), "p95_s": float(np.percentile(t, 95)),
            "ok": bool(same),
            "note": note + ("" if same else "; a repeated QP ended differently from the loop"),
        })
    return rows


if __name__ == "__main__":
    for r in run(quick=True):
        print(f"{r['case']}: {r['median_s'] * 1e6:.1f} us (p95 {r['p95_s'] * 1e6:.1f}), "
              f"ok={r['ok']}; {r['note']}")
