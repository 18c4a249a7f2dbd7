"""Design time of the robust controllers as the plant grows: the chain of masses.

Plant: ``cases.chain_of_masses`` (n/2 masses on springs, one force each, ZOH at 0.1 s,
LQR K, |u| <= 1, |x| <= 5, W the box of half-width 0.01), horizon N = 10, from the
first mass displaced by 0.5.  For each n:

* ``OptimizationFreeController`` design (support-function tightening by the Zonotope W,
  LP-only terminal set), then a 300-step closed loop under seeded uniform and
  adversarial disturbances (violations must be 0) and the online step time;
* ``TubeMPC`` design with the zonotope mRPI tube (``representation="zonotope"``,
  ε = 0.01), then 300-step closed loops under the same two disturbances;
* ``TubeMPC`` with a reduced tube (``tube_order=k``, :data:`REDUCED_TUBE_ORDER`; the
  tube ``F_j ⊕ T`` of ``rs.mrpi(..., order=k)``, an exact head and a containment-LP
  tail) at n <= 12: generators, design time, the same closed loops and the QP step, to
  compare with the full-tube row of the same n;
* the exact-polytope route as the baseline row where it finishes in reasonable time,
  else a row with ``ok=False`` and the reason: for the optimization-free controller W as
  a V-polytope (its 2^n corners; support functions are maxima over the vertices), for
  tube MPC the explicit polytopic mRPI (a Minkowski sum of vertex sets).  The design
  code before the support-function route (vertex enumeration of A_K^N W and of the
  terminal set in the emptiness tests) took 105 s at n = 8 on this machine; that route
  no longer exists in the code, so it is quoted in the skip notes, not rerun.

Rows report wall times of one design (``median_s`` is that one time).  The machine is
shared, so absolute times vary by a factor ~2 between runs; compare rows of one run.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

STEPS = 300
#: largest n at which the exact-polytope route is run (beyond: skipped with the reason)
POLYTOPE_OFC_MAX_N = 10
POLYTOPE_TUBE_MAX_N = 2
#: ε of the mRPI tube (W has half-width 0.01; a coarser ε means fewer tube generators)
TUBE_EPSILON = 1e-2
#: library label of the tube baseline rows
TUBE_BASELINE = "robustsets, explicit polytope mRPI tube (baseline)"
#: tube_order of the reduced-tube rows, per n: the smallest order tried (2, 3, 4, 6, 8,
#: 16, 20, 24, 32) whose tube leaves the tightened constraints non-empty (W the box 0.01,
#: |u| <= 1); at n = 10 one step above it (order 20 leaves 0.3 % of an input bound)
REDUCED_TUBE_ORDER = {2: 3, 4: 4, 6: 8, 8: 20, 10: 24, 12: 32}
#: library label of the reduced-tube rows
REDUCED_TUBE = "robustsets zonotope tube, reduced (tube_order)"
#: a design slower than this stops the sweep for larger n
SWEEP_LIMIT_S = 90.0


def _row(case: str, library: str, seconds: float | None, ok: bool, note: str,
         **extra: Any) -> dict:
    return {"case": case, "library": library, "median_s": seconds, "p95_s": None,
            "ok": ok, "note": note, **extra}


def _closed_loops(ctrl: Any, chain: Any, tube: bool) -> tuple[int, float, float]:
    """(violations, min margin, median online step) over a uniform and an adversarial run."""
    from controllers import simulate
    from controllers.robust import Adversarial, LinearPlant, UniformInW
    omega = ctrl.omega if tube else ctrl.design.omega
    gens = [UniformInW(chain.W),
            Adversarial(chain.W, omega.closed_loop(chain.K), omega.g)]
    plant = LinearPlant(chain.A, chain.B)
    viol, margin, times = 0, np.inf, []
    for i, gen in enumerate(gens):
        sim = simulate(ctrl, plant, chain.x0(0.1), STEPS, gen, seed=i)
        viol += sim.violations
        margin = min(margin, sim.min_margin)
        times.append(sim.times[1:])
    return viol, float(margin), float(np.median(np.concatenate(times)))


def _ofc(chain: Any, W: Any) -> tuple[float, Any]:
    from controllers import OptimizationFreeController
    t0 = time.perf_counter()
    ctrl = OptimizationFreeController(chain.A, chain.B, chain.K, W, chain.Omega, N=10)
    return time.perf_counter() - t0, ctrl


def _tube(chain: Any, representation: str, order: float | None = None
          ) -> tuple[float, Any]:
    from controllers import TubeMPC
    t0 = time.perf_counter()
    W = chain.W if representation == "zonotope" else chain.W_polytope
    ctrl = TubeMPC(chain.A, chain.B, chain.K, W, chain.Omega, N=10,
                   mrpi_epsilon=TUBE_EPSILON, representation=representation,
                   tube_order=order)
    return time.perf_counter() - t0, ctrl


def _reduced_tube_row(chain: Any, case: str, n: int) -> dict:
    """The reduced-tube row of one n (tube_order = REDUCED_TUBE_ORDER[n])."""
    order = REDUCED_TUBE_ORDER[n]
    try:
        secs, ctrl = _tube(chain, "zonotope", order)
    except Exception as exc:  # a failed design is a result, not a crash
        return _row(case, REDUCED_TUBE, None, False, f"tube_order={order}: failed: {exc}",
                    n=n)
    viol, margin, step = _closed_loops(ctrl, chain, tube=True)
    tight = float(np.max(1.0 - ctrl.gbar / ctrl.omega.g))
    return _row(case, REDUCED_TUBE, secs, viol == 0,
                f"tube_order={order}: {ctrl.Z.generators.shape[1]} generators (<= "
                f"{order * n}); largest tightening {tight:.2f} of a bound; closed loops "
                f"2x{STEPS} steps: {viol} violations, min margin {margin:.3g}; QP step "
                f"{step * 1e3:.1f} ms", n=n, online_step_s=step,
                generators=int(ctrl.Z.generators.shape[1]))


def run(quick: bool = False) -> list[dict]:
    """Benchmark rows (see the module docstring); ``quick`` stops at n = 8."""
    import robustsets as rs
    from cases.chain_of_masses import chain_of_masses

    sizes = (2, 4, 6, 8) if quick else (2, 4, 6, 8, 10, 12, 16, 20)
    rows: list[dict] = []
    ofc_on, tube_on = True, True
    for n in sizes:
        chain = chain_of_masses(n)
        case = f"chain n={n} OFC design"
        if ofc_on:
            secs, ctrl = _ofc(chain, chain.W)
            viol, margin, step = _closed_loops(ctrl, chain, tube=False)
            rows.append(_row(case, "robustsets zonotope W, LP-only", secs,
                             viol == 0, f"closed loops 2x{STEPS} steps: {viol} violations, "
                             f"min margin {margin:.3g}; online step {step * 1e6:.1f} us",
                             n=n, online_step_s=step))
            ofc_on = secs < SWEEP_LIMIT_S
        else:
            rows.append(_row(case, "robustsets zonotope W, LP-only", None, False,
                             f"skipped: the design at the previous n took > "
                             f"{SWEEP_LIMIT_S:.0f} s", n=n))
        label = "robustsets, polytope W by its 2^n vertices (baseline)"
        if n <= POLYTOPE_OFC_MAX_N:
            corners = chain.w_max * np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
            secs, ctrl = _ofc(chain, rs.Polytope.from_vrep(corners))
            rows_xf = ctrl.terminal_set.hrep(minimal=False)[0].shape[0]
            rows.append(_row(case, label, secs, True,
                             f"{corners.shape[0]} vertices; terminal set with {rows_xf} "
                             "rows", n=n))
        else:
            rows.append(_row(case, label, None, False,
                             f"skipped: 2^{n} = {2 ** n} vertices (the pre-change vertex "
                             "route took 105 s already at n = 8)", n=n))
        case = f"chain n={n} TubeMPC design"
        if tube_on:
            try:
                secs, ctrl = _tube(chain, "zonotope")
            except Exception as exc:  # a failed design is a result, not a crash
                rows.append(_row(case, "robustsets zonotope tube", None, False,
                                 f"failed: {exc}", n=n))
                tube_on = False
            else:
                viol, margin, step = _closed_loops(ctrl, chain, tube=True)
                rows.append(_row(case, "robustsets zonotope tube", secs, viol == 0,
                                 f"tube with {ctrl.Z.generators.shape[1]} generators; "
                                 f"closed loops 2x{STEPS} steps: {viol} violations, min "
                                 f"margin {margin:.3g}; QP step {step * 1e3:.1f} ms",
                                 n=n, online_step_s=step))
                tube_on = secs < SWEEP_LIMIT_S
        else:
            rows.append(_row(case, "robustsets zonotope tube", None, False,
                             "skipped: the design at the previous n failed or took > "
                             f"{SWEEP_LIMIT_S:.0f} s", n=n))
        if n in REDUCED_TUBE_ORDER:
            rows.append(_reduced_tube_row(chain, case, n))
        if n <= POLYTOPE_TUBE_MAX_N:
            secs, ctrl = _tube(chain, "polytope")
            rows.append(_row(case, TUBE_BASELINE, secs, True,
                             f"tube with {ctrl.Z.hrep(minimal=False)[0].shape[0]} facets",
                             n=n))
        else:
            rows.append(_row(case, TUBE_BASELINE, None, False,
                             "skipped: the explicit polytopic mRPI alone takes > 100 s "
                             "at n = 4 (measured, ε = 0.01; its facet count grows like "
                             f"s^(n-1)), n = {n}", n=n))
    return rows


if __name__ == "__main__":
    for row in run(quick=True):
        print(row)
