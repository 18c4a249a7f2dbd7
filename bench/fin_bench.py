"""Fin-stabilizer timings (chapter 4): offline design, the reset LP, one online step of the
optimization-free controller against one step of the robust MPC (the thesis claims
"three orders of magnitude" less time per step).

``run(quick)`` returns one row per measurement (keys of the common bench protocol).
"""

from __future__ import annotations

from time import perf_counter

import numpy as np


def _stats(times: list[float] | np.ndarray) -> tuple[float, float]:
    t = np.asarray(times, dtype=float)
    return float(np.median(t)), float(np.percentile(t, 95))


def run(quick: bool = False) -> list[dict]:
    """Measure the fin-stabilizer design and closed loops; see the module docstring."""
    from cases import fin_stabilizer as fs

    rows: list[dict] = []
    repeats = 2 if quick else 5
    case = fs.FinStabilizer.from_dissertation()
    design_times = []
    design = None
    for _ in range(repeats):
        fs.clear_cache()
        t0 = perf_counter()
        design = fs.chapter4_design(case)
        design.R.vertices  # noqa: B018 - force the region's vertex form
        design_times.append(perf_counter() - t0)
    assert design is not None
    med, p95 = _stats(design_times)
    rows.append({"case": "fin ch4: offline design (mRPI, X_f, controller, region)",
                 "library": "robustsets", "median_s": med, "p95_s": p95,
                 "ok": bool(design.F_K_inside_X_t and design.x0_in_R),
                 "note": f"area R = {design.areas['R']:.4f}"})
    steps = 80 if quick else 200
    try:
        loops = fs.chapter4_loops(case, steps=steps)
    except ImportError as exc:  # RobustMPC not available
        rows.append({"case": "fin ch4: closed loops", "library": "robustsets",
                     "median_s": None, "p95_s": None, "ok": False, "note": str(exc)})
        return rows
    for name, loop in loops.items():
        med, p95 = _stats(loop.step_times)
        ok = (loop.max_alpha_e <= case.alpha_stall + 1e-9
              and loop.max_alpha_m <= case.alpha_sat + 1e-9 and loop.entry_time is not None)
        rows.append({"case": f"fin ch4: one online step, {name}", "library": "controllers",
                     "median_s": med, "p95_s": p95, "ok": bool(ok),
                     "note": f"{steps} steps; entry into X_t at {loop.entry_time} s"})
    of = loops["optimization-free"]
    inits = []
    for _ in range(repeats * 4):
        t0 = perf_counter()
        design.controller.reset(case.x0)
        inits.append(perf_counter() - t0)
    med, p95 = _stats(inits)
    rows.append({"case": "fin ch4: reset LP of the optimization-free controller",
                 "library": "controllers", "median_s": med, "p95_s": p95,
                 "ok": bool(of.entry_time is not None), "note": "one LP at k = 0"})
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in run(quick=True):
        print(row)
