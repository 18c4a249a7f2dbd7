"""Per-call cost of the model layer's entries an MPC step makes (a development tool of
issue 18, not a bench row).

For one problem at the solution of a solve: ``linearize`` (first order, second order,
and the lazy Hessians' share), ``merit_parts``, ``stage_constraints``, ``state_values``
and ``simulate``, each the minimum over 30 repeats of the CPU time (``time.process_time``,
less disturbed by other processes than the wall clock on a shared machine) per call,
measured outside a pinned call and inside one (as in a solver's step, where
``compiled.enabled()`` costs no environment lookup).  Compare two checkouts by running
it in each, interleaved::

    PYTHONPATH=. python -m bench._model_calls vdp [N]

Problems: ``vdp``, ``cart``, ``uni`` (the loop problems of :mod:`bench._nmpc_problems`)
and ``dcdc`` (the DC/DC converter's overload scenario at 150 us; discrete model).
"""

from __future__ import annotations

import sys
import time
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from bench._nmpc_warm import warm_kernels
from controllers.nmpc import InPASQP, compiled


def _problem(name: str) -> tuple[Any, np.ndarray]:
    """(the problem, an initial state)."""
    if name == "dcdc":
        from dataclasses import replace

        from cases import dcdc_converter as dc

        return dc.make_ocp(replace(dc.SCENARIOS["3.7"], sampling="150us"))[0], np.array(
            [3.0, -2.0])
    from bench._nmpc_problems import cart_pole, unicycle, van_der_pol

    p = {"vdp": van_der_pol, "cart": cart_pole, "uni": unicycle}[name]()
    return p.ocp(), p.x0


def _per_call(f: Callable[[], Any], n: int = 5000) -> float:
    """Minimum over 30 repeats of the CPU microseconds per call of ``f``."""
    return min(timeit.repeat(f, number=n, repeat=30, timer=time.process_time)) / n * 1e6


def measure(ocp: Any, x0: np.ndarray) -> dict[str, tuple[float, float]]:
    """Microseconds per call of each model-layer entry at the solution from ``x0``,
    (outside, inside) a pinned call."""
    r = InPASQP(ocp, tol=1e-8, max_iter=500, raise_on_failure=False).solve(x0)
    x, u, lam, mu, mub = r.x, r.u, r.lam, r.mu, r.mubar
    m = ocp.model

    def run() -> dict[str, float]:
        o = {"linearize(first order)": _per_call(
            lambda: ocp.linearize(x, u, lam, mu, mub, second_order=False))}
        o["linearize(second order)"] = _per_call(lambda: ocp.linearize(x, u, lam, mu, mub))
        o["  lazy Hessians (share)"] = _per_call(
            lambda: ocp.linearize(x, u, lam, mu, mub, second_order=False).Hxx
        ) - o["linearize(first order)"]
        o["merit_parts"] = _per_call(lambda: ocp.merit_parts(x, u, x0))
        if m.nc:
            o["stage_constraints"] = _per_call(lambda: m.stage_constraints(x[:-1], u))
        if m.ncs:
            o["state_values"] = _per_call(lambda: m.state_values(x))
        o["simulate"] = _per_call(lambda: ocp.simulate(x0, u))
        return o

    plain = run()
    pinned = compiled.pinned(run)()
    return {k: (plain[k], pinned[k]) for k in plain}


def main(name: str, N: int = 0) -> None:
    """Print the table for problem ``name`` (horizon ``N`` when given)."""
    ocp, x0 = _problem(name)
    if N:
        ocp = ocp.with_horizon(N)
    warm_kernels(ocp)
    rows = measure(ocp, x0)
    print(f"{name} N={ocp.N} nx={ocp.nx} nu={ocp.nu} nc={ocp.nc} ncs={ocp.ncs}: "
          "CPU us per call, outside / inside a pinned call")
    for k, (a, b) in rows.items():
        print(f"  {k:26s} {a:7.2f} {b:7.2f}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 0)
