"""MPC loops of the three problem classes of issue 18 and the ship against CasADi.

Problems (bench/_nmpc_problems.py): a Van der Pol oscillator with a state bound (N = 20),
a force-limited cart-pole (N = 30), a unicycle tracking a circle with two inputs
(N = 25) and the ship steering problem of the NMPC bench (5 states, 2 inputs, N = 140);
10 % weaker input gain in the plant, state kicks at steps 20 and 40, 60 steps.

Per step, all four solvers solve the *same* problem at the *same* measured state: the
plant is driven by InPA-SQP's input, and each solver warm-starts from its own previous
solution (ours: ``step`` with its shift; CasADi: the shifted primal and multipliers).
The solvers are called in an order that rotates every step, so machine load hits all
alike, and the loop runs 3 (quick) or 5 times with fresh solvers: it has no noise, so
every repeat sees the same states, and a step's time is its fastest over the repeats.
Tolerances: ``tol`` = 1e-8 on ‖Λ‖_∞ for ours, ``tol_pr = tol_du = tol`` for sqpmethod,
``tol`` for IPOPT (warm start, mu_init 1e-4).  Every kernel is built and every solver has
made one untimed solve (the off-line k = 0 solve, all started from InPA-SQP's) before the
clock starts.

Rows per problem: median and p95 step time, QP solves and SQP iterations per step (CasADi:
its iterations), the largest difference of the applied input u_0 from InPA-SQP's over the
run (agreement to 1e-6 is the issue's accuracy target), steps with a bound active, and on
InPA-SQP's row the ratios InPA/sqpmethod and InPA/IPOPT of the medians.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from bench._casadi_ocp import IPOPT, SQPMETHOD, nlpsols, tol_note
from bench._nmpc_problems import LoopProblem, casadi_nlp, casadi_shift, problems
from bench._nmpc_warm import warm_kernels
from controllers.nmpc import ActiveSetSQP, InPASQP, NMPCResult

#: largest difference of u_0 from InPA-SQP's that counts as "the same input"
AGREE = 1e-6
STEPS = 60
TOL = 1e-8
#: problems with a longer horizon run their loop once in quick mode
LONG_HORIZON = 100
OURS = ("InPASQP", "ActiveSetSQP")
PEERS = (SQPMETHOD, IPOPT)


class _Ours:
    """One of our solvers in the loop: ``step`` at the measured state."""

    def __init__(self, cls: type, ocp: Any, init: NMPCResult | None, x0: np.ndarray,
                 initialization: str, options: dict[str, str]) -> None:
        self.solver = cls(ocp, tol=TOL, max_iter=500, raise_on_failure=False,
                          initialization=initialization, **options)
        res = self.solver.solve(x0, warm_start=init) if init is not None else self.solver.solve(x0)
        self.first = res

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, float, float, bool]:
        res = self.solver.step(x)
        return (res.u[0].copy(), res.iterations, res.extra.get("sqp_iterations", np.nan),
                bool(res.converged))


class _Casadi:
    """A CasADi nlpsol on the same per-step problem, warm-started from its last solution."""

    def __init__(self, p: LoopProblem, solver: Any, data: dict[str, Any], first: NMPCResult
                 ) -> None:
        self.p, self.solver, self.d = p, solver, data
        w0 = np.concatenate([np.concatenate([first.x[k], first.u[k]]) for k in range(p.N)]
                            + [first.x[p.N]])
        self.sol = self._solve(first.x[0], w0, None, None)

    def _solve(self, x: np.ndarray, w0: np.ndarray, lx: np.ndarray | None,
               lg: np.ndarray | None) -> Any:
        kw: dict[str, Any] = {"x0": w0, "p": x, "lbx": self.d["lbx"], "ubx": self.d["ubx"],
                              "lbg": self.d["lbg"], "ubg": self.d["ubg"]}
        if lx is not None:
            kw.update(lam_x0=lx, lam_g0=lg)
        return self.solver(**kw)

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, float, float, bool]:
        w0, lx, lg = casadi_shift(self.p, np.asarray(self.sol["x"]), np.asarray(self.sol["lam_x"]),
                                  np.asarray(self.sol["lam_g"]))
        self.sol = self._solve(x, w0, lx, lg)
        st = self.solver.stats()
        wv = np.asarray(self.sol["x"]).ravel()
        its = float(st.get("iter_count", np.nan))
        return wv[self.p.nx: self.p.nx + self.p.nu].copy(), its, its, bool(st.get("success"))


def _casadi_solvers(p: LoopProblem) -> tuple[dict[str, Any], dict[str, Any]] | str:
    try:
        import casadi  # noqa: F401
    except ImportError:
        return "casadi not installed"
    data = casadi_nlp(p)
    return nlpsols(data["nlp"], TOL), data


def _active(res: NMPCResult) -> bool:
    """Whether the solution holds a bound with equality anywhere on the horizon (its final
    working set of input or state bounds is not empty)."""
    return bool(np.any(res.active) or np.any(res.active_state))


def _one_run(p: LoopProblem, ocp: Any, peers: tuple[dict[str, Any], dict[str, Any]] | str,
             steps: int) -> dict[str, Any]:
    """One pass of the closed loop with fresh solvers (the off-line k = 0 solve untimed)."""
    inpa = _Ours(InPASQP, ocp, None, p.x0, p.initialization, p.options)
    runners: dict[str, Any] = {OURS[0]: inpa, OURS[1]: _Ours(ActiveSetSQP, ocp, inpa.first, p.x0,
                                                              p.initialization, p.options)}
    if not isinstance(peers, str):
        made, data = peers
        for name, solver in made.items():
            runners[name] = _Casadi(p, solver, data, inpa.first)
    out: dict[str, Any] = {n: {"times": [], "qp": [], "sqp": [], "u": [], "ok": []}
                           for n in runners}
    names = list(runners)
    x = p.x0.copy()
    u_apply = inpa.first.u[0]
    active = 0
    for k in range(steps):
        x = p.plant(x, u_apply) + p.kicks.get(k, 0.0)
        order = names[k % len(names):] + names[: k % len(names)]
        for name in order:
            t0 = time.perf_counter()
            u0, qp, sqp, ok = runners[name](x)
            out[name]["times"].append(time.perf_counter() - t0)
            for key, v in (("qp", qp), ("sqp", sqp), ("u", u0), ("ok", ok)):
                out[name][key].append(v)
        u_apply = out[OURS[0]]["u"][-1]
        active += _active(inpa.solver.last_result)
    for name in names:
        for key in ("times", "qp", "sqp", "u", "ok"):
            out[name][key] = np.array(out[name][key])
    out["active_steps"] = active
    return out


def loop(p: LoopProblem, steps: int = STEPS, repeats: int = 3) -> dict[str, Any]:
    """Run the closed loop of ``p`` ``repeats`` times (see the module docstring).

    No noise: the plant mismatch and the kicks are the disturbances, so every repeat sees
    the same states and warm starts, and a step's time is its fastest over the repeats
    (machine load only adds time); ``repeat_diff`` is the largest input difference
    between repeats (0 when the solvers are deterministic)."""
    ocp = p.ocp()
    warm_kernels(ocp)
    peers = _casadi_solvers(p)
    runs = [_one_run(p, ocp, peers, steps) for _ in range(max(1, repeats))]
    out = runs[0]
    ref = out[OURS[0]]["u"]
    names = [n for n in out if isinstance(out[n], dict)]
    spread = 0.0
    for name in names:
        r = out[name]
        r["times"] = np.min([run[name]["times"] for run in runs], axis=0)
        r["diff"] = float(np.abs(r["u"] - ref).max())
        spread = max(spread, *(float(np.abs(run[name]["u"] - r["u"]).max()) for run in runs))
    out["repeat_diff"] = spread
    out["repeats"] = len(runs)
    out["skipped"] = peers if isinstance(peers, str) else None
    return out


def _rows(p: LoopProblem, r: dict[str, Any], steps: int) -> list[dict[str, Any]]:
    case = f"{p.name} MPC N={p.N} ({steps} steps)"
    med = {n: float(np.median(r[n]["times"])) for n in r if isinstance(r[n], dict)}
    rows = []
    for name in (*OURS, *PEERS):
        if name not in r:
            continue
        rr = r[name]
        lib = f"robustsets {name}" if name in OURS else name
        agree = name == OURS[0] or rr["diff"] <= AGREE
        note = (f"QP solves/step {rr['qp'].mean():.2f}, SQP iterations/step "
                f"{np.nanmean(rr['sqp']):.2f}" if name in OURS
                else f"iterations/step {np.nanmean(rr['qp']):.2f}")
        note += f"; not converged {int((~rr['ok']).sum())}"
        if name != OURS[0]:
            note += (f"; max |u0 - u0(InPA)| {rr['diff']:.1e} "
                     f"({'agrees' if agree else 'DISAGREES'} to {AGREE:g})"
                     f"{tol_note(name, TOL)}")
        else:
            note += (f"; a bound active (InPA's working set) in {r['active_steps']}/{steps} "
                     f"steps; step time = fastest of {r['repeats']} repeats (inputs equal "
                     f"across repeats to {r['repeat_diff']:.0e}); "
                     + "; ".join(f"InPA/{k.split()[1]} {med[name] / med[k]:.2f}"
                                 for k in PEERS if k in med)
                     + f"; InPA/SQP {med[name] / med[OURS[1]]:.2f}")
        rows.append({"case": case, "library": lib, "median_s": med[name],
                     "p95_s": float(np.percentile(rr["times"], 95)),
                     "ok": bool(agree and rr["ok"].all()), "note": note,
                     "qp_per_step": float(rr["qp"].mean()), "max_u_diff": rr["diff"]})
    if r["skipped"]:
        rows.append({"case": case, "library": "casadi", "median_s": None, "p95_s": None,
                     "ok": False, "note": r["skipped"]})
    return rows


def run(quick: bool = False) -> list[dict[str, Any]]:
    """Rows of the four MPC loops (see the module docstring).

    Parameters
    ----------
    quick
        Three repeats of each loop instead of five, one of the ship's (N = 140 >
        :data:`LONG_HORIZON`): about 1 min with warm caches.

    Returns
    -------
    list of dict
        Four rows per problem (InPASQP, ActiveSetSQP, sqpmethod+qrqp, IPOPT) with
        ``qp_per_step`` and ``max_u_diff`` besides the runner's keys.
    """
    rows: list[dict[str, Any]] = []
    for p in problems():
        repeats = 3 if quick else 5
        if quick and p.N > LONG_HORIZON:
            repeats = 1
        rows += _rows(p, loop(p, STEPS, repeats), STEPS)
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        med = row["median_s"]
        print(f"{row['case']:<42} {row['library']:<34} "
              f"{'-' if med is None else f'{med * 1e3:7.3f} ms'} {row['ok']!s:<5} {row['note']}")
