"""Ship loop under the two globalisation settings (issue 17 item 3): cost per MPC step.

Each row is one (setting, solver) closed loop of the ship-steering case at T = 0.1 min,
N = 140: ``ShipSetup(globalization="merit")`` (the solvers' defaults: eigenvalue
projection of a non-convex QP, ℓ1 merit line search) and ``"filter"`` (inertia
correction and the filter line search with second-order correction, the case's
default).  ``median_s``/``p95_s`` are over the MPC steps (per-step medians over repeated
identical runs, :func:`cases.nmpc_common.step_times`), the off-line first solve
excluded; the note gives the QP solves per step (max, the step where it occurs, median,
max/median) next to the times.  ``ok``: every step converged and, for ``"filter"``, the
closed loop equals the ``"merit"`` one to plotting accuracy (states within 1e-3 and
inputs within 2e-3 of their plotted ranges) with no step above 50 QP solves.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np


def _row(case: str, library: str, secs: np.ndarray, ok: bool, note: str) -> dict[str, Any]:
    return {"case": case, "library": library, "median_s": float(np.median(secs)),
            "p95_s": float(np.percentile(secs, 95)), "ok": ok, "note": note}


def run(quick: bool = False) -> list[dict[str, Any]]:
    """All rows (``quick``: 40 steps, which include the slow steps 28-38, one repeat)."""
    from cases import ship_steering as ss
    from cases.nmpc_common import step_times

    steps, reps = (40, 1) if quick else (100, 2)
    rows: list[dict[str, Any]] = []
    base = ss.ShipSetup(steps=steps)
    ocp = ss.make_ocp(base)
    runs: dict[tuple[str, str], Any] = {}
    for g in ("merit", "filter"):
        s = replace(base, globalization=g)
        for kind in ("inpa", "sqp"):
            runs[g, kind] = ss.simulate(s, kind, ocp)
            secs, its = step_times(lambda s=s, kind=kind: ss.simulate(s, kind, ocp).log, reps)
            it = np.asarray(its[1:])
            run = runs[g, kind]
            ok = all(run.log.converged)
            if g == "filter":
                ref = runs["merit", kind]
                ok = bool(ok and it.max() <= 50
                          and np.all(np.abs(run.x - ref.x).max(axis=0)
                                     <= 1e-3 * np.ptp(ref.x, axis=0))
                          and np.all(np.abs(run.u - ref.u).max(axis=0)
                                     <= 2e-3 * np.ptp(ref.u, axis=0)))
            lib = {"inpa": "robustsets InPASQP", "sqp": "robustsets ActiveSetSQP"}[kind]
            rows.append(_row(
                f"ship steering T=0.1min N={base.N} ({steps} steps) globalization={g}",
                lib, np.asarray(secs[1:]), ok,
                f"QP solves per step: max {it.max()} (step {int(it.argmax()) + 1}), median "
                f"{np.median(it):g}, max/median {it.max() / np.median(it):.2f}, mean "
                f"{it.mean():.2f}; mean {np.mean(secs[1:]) * 1e3:.2f} ms/step, slowest "
                f"{np.max(secs[1:]) * 1e3:.1f} ms"))
    return rows


if __name__ == "__main__":
    import sys

    for r in run(quick="--quick" in sys.argv):
        print(r)
