"""Benchmark of the chapter-2 NMPC solvers (InPA-SQP vs active-set SQP, N scaling, CasADi).

Run ``python bench/nmpc_bench.py`` (add ``--quick`` for fewer steps; the N = 20 loop,
issue 18's ratio target, keeps its 40 steps: a 15-step median falls in the swing-up
transient and moved between 0.53 and 0.91 of sqpmethod across runs).  Prints markdown
tables: per-step time (median, p95), iterations and ‖Λ‖ at exit for InPA-SQP and
ActiveSetSQP on the same formulation with the same shifted warm start (SQP: inputs
rolled out from the measured state, no NE correction), time per iteration versus N
with a fitted log-log exponent, and CasADi (IPOPT warm-started, sqpmethod + qrqp) when
``import casadi`` works: the peers solve at the states InPA-SQP's loop measured, and
their rows say the largest difference of their input from InPA-SQP's (ok: within 1e-6).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, cast

import numpy as np

from bench._casadi_ocp import ipopt_tol, tol_note
from bench._nmpc_warm import warm_kernels
from cases.inverted_pendulum import BENCH_Q, X_UP, benchmark_ocp, pendulum_ode
from cases.ship_steering import ship_ode
from controllers.nmpc import ActiveSetSQP, InPASQP, OptimalControlProblem, compiled, integrate, ops

XR = X_UP
DT = 0.1


def pendulum_ocp(N: int) -> OptimalControlProblem:
    """The tests' and benchmarks' pendulum problem (no state constraint)."""
    return benchmark_ocp(N)


def ship_ocp(N: int = 140, dt: float = 0.1) -> OptimalControlProblem:
    """(2.87)-(2.90), T = 0.1 min, smooth (u_t² + ε²)^{3/4}.

    See docs/data_readings.md, 'Ship steering: time step' and 'Ship steering: thrust cost'.
    """
    return OptimalControlProblem.from_continuous(
        5, 2, N, ship_ode,
        stage_cost=lambda x, u: 0.1 * u[0] ** 2 + 10.0 * ops.smooth_pow_abs(u[1], 1.5, 1e-2),
        terminal_cost=lambda x: 2000.0 * (x[0] ** 2 + x[1] ** 2),
        constraints=lambda x, u: np.array([0.02 - u[0], u[0] - 0.61, u[1] - 0.215,
                                           -u[1] - 0.215]),
        dt=dt, method="euler",
    )


def offline_solution(ocp: OptimalControlProblem, x0: np.ndarray, tol: float) -> Any:
    """The k = 0 solution, computed off-line as in 2.2.4 (untimed, large iteration cap)."""
    return ActiveSetSQP(ocp, tol=tol, max_iter=5000).solve(x0)


def mpc_loop(ocp: OptimalControlProblem, cls: type, x0: np.ndarray, plant: Callable,
             steps: int, noise: float, tol: float, seed: int = 0,
             initial: Any = None) -> dict[str, Any]:
    """Closed loop: both methods start from the same off-line solution ``initial``.

    The model's kernels are built and the solver makes its first (untimed) solve before
    the clock starts, so no compile falls inside a timed step."""
    warm_kernels(ocp)
    solver = cls(ocp, tol=tol, max_iter=200, raise_on_failure=False)
    rng = np.random.default_rng(seed)
    x = x0.copy()
    res = solver.solve(x, warm_start=initial) if initial is not None else solver.solve(x)
    times, its, sqp_its, kkts, fails, us, xs = [], [], [], [], 0, [], []
    for _ in range(steps):
        x = plant(x, res.u[0]) + noise * rng.standard_normal(x.size)
        xs.append(x.copy())
        t = time.perf_counter()
        res = solver.step(x)
        times.append(time.perf_counter() - t)
        its.append(res.iterations)
        sqp_its.append(res.extra.get("sqp_iterations", res.iterations))
        kkts.append(res.kkt_residual)
        us.append(res.u[0].copy())
        fails += not res.converged
    return {"times": np.array(times), "iters": np.array(its), "sqp_iters": np.array(sqp_its),
            "kkt": np.array(kkts), "fails": fails, "u": np.array(us), "x": np.array(xs)}


def _row(name: str, r: dict[str, Any]) -> str:
    t = r["times"] * 1e3
    return (f"| {name} | {np.median(t):.2f} | {np.percentile(t, 95):.2f} | "
            f"{r['iters'].mean():.2f} | {r['sqp_iters'].mean():.2f} | {r['kkt'].max():.1e} | "
            f"{r['fails']} |")


def bench_pendulum(N: int, steps: int = 40) -> dict[str, Any]:
    ocp = pendulum_ocp(N)

    def plant(x, u):  # true system: 10 % weaker input gain (model mismatch)
        return integrate(lambda xx, uu: pendulum_ode(xx, 0.9 * uu), x, u, DT, "rk4", 4)

    x0 = np.array([np.pi - 0.5, 0.0, 0.3, 0.0])
    warm_kernels(ocp)
    init = offline_solution(ocp, x0, 1e-6)
    out: dict[str, Any] = {c.__name__: mpc_loop(ocp, c, x0, plant, steps, 0.02, 1e-6,
                                                 initial=init) for c in (InPASQP, ActiveSetSQP)}
    out["ocp"] = ocp
    return out


def bench_ship(N: int = 140, steps: int = 20) -> dict[str, Any]:
    ocp = ship_ocp(N)

    def plant(x, u):
        return integrate(ship_ode, x, u, 0.1, "euler", 1)

    x0 = np.array([3.0, 0.0, np.pi / 3, 0.0, 0.25])
    warm_kernels(ocp)
    t = time.perf_counter()
    init = offline_solution(ocp, x0, 1e-6)
    offline_s = time.perf_counter() - t
    out: dict[str, Any] = {c.__name__: mpc_loop(ocp, c, x0, plant, steps, 1e-3, 1e-6,
                                                 initial=init) for c in (InPASQP, ActiveSetSQP)}
    out["offline"] = {"seconds": offline_s, "iterations": init.iterations,
                      "sqp_iterations": init.extra.get("sqp_iterations")}
    out["init"] = init
    out["ocp"] = ocp
    return out


def bench_scaling(Ns: tuple[int, ...] = (10, 30, 100, 300, 1000)) -> dict[str, Any]:
    """Time per QP solve (one recursion) and per SQP iteration (with the linearisation and
    line search) of a warm re-solve from a perturbed state, best of 3, pendulum, InPASQP.

    The re-solve starts from the converged solution at the unperturbed state, which the
    lifted cold start reaches in 5-8 QP solves at every N here.  (The default cold start
    rolls zero inputs out over the whole horizon: at N = 1000 the unstable pendulum's
    rollout needs 1620 QP solves, and with the old cap of 400 the "warm" re-solve started
    from an unconverged point and took 177 SQP iterations with projected Hessians -- a
    different, much harder problem than this table measures; measured, issue 18.  A cold
    solve that does not converge raises.  ActiveSetSQP's warm start rolls the old inputs
    out from the perturbed state, which diverges the same way over long horizons.)"""
    base = pendulum_ocp(10)
    per_it, per_sqp, solves = [], [], []
    for N in Ns:
        ocp = base.with_horizon(N)
        warm_kernels(ocp)
        s = InPASQP(ocp, tol=1e-8, max_iter=400, initialization="lifted")
        x0 = np.array([np.pi - 0.2, 0.0, 0.1, 0.0])
        r = s.solve(x0)  # (raises NotConvergedError when the start is not a solution)
        best = best_sqp = np.inf
        for _ in range(3):
            t = time.perf_counter()
            r2 = s.solve(x0 + 0.01, warm_start=r)
            el = time.perf_counter() - t
            best = min(best, el / max(r2.iterations, 1))
            best_sqp = min(best_sqp, el / max(r2.extra.get("sqp_iterations", 1), 1))
        per_it.append(best)
        per_sqp.append(best_sqp)
        solves.append((r.iterations, r2.iterations, r2.extra["sqp_iterations"]))
    slope = float(np.polyfit(np.log(Ns), np.log(per_it), 1)[0])
    slope_sqp = float(np.polyfit(np.log(Ns), np.log(per_sqp), 1)[0])
    return {"N": Ns, "per_iteration": per_it, "per_sqp_iteration": per_sqp,
            "exponent": slope, "exponent_sqp": slope_sqp, "solves": solves}


def bench_casadi(N: int, steps: int = 40, states: np.ndarray | None = None,
                 u_ref: np.ndarray | None = None) -> dict[str, Any] | str:
    """CasADi's IPOPT (warm) and sqpmethod+qrqp on the same per-step problem.

    With ``states`` (the measured states of InPA-SQP's loop) each solver solves at those
    states, warm-started from its own previous solution, and ``u_ref`` (InPA-SQP's
    inputs there) gives the largest input difference ``max_u_diff``; without, each runs
    its own closed loop."""
    try:
        import casadi as ca
    except ImportError:
        return "casadi not installed (pip install casadi) -- skipped"
    try:  # the case's model calls NumPy on SX values: keep CasADi's legacy result types
        ca.GlobalOptions.setNumpyMode(-1)  # (silently; casadi >= 3.8 warns otherwise)
    except AttributeError:
        pass
    X = ca.SX.sym("x", 4)
    U = ca.SX.sym("u", 1)
    rhs = ca.vertcat(*pendulum_ode([X[i] for i in range(4)], [U[0]]))  # the case's model
    ode = ca.Function("ode", [X, U], [rhs])
    k1 = ode(X, U)
    k2 = ode(X + DT / 2 * k1, U)
    k3 = ode(X + DT / 2 * k2, U)
    k4 = ode(X + DT * k3, U)
    F = ca.Function("F", [X, U], [X + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    Qc, xr = ca.DM(BENCH_Q), ca.DM(XR)
    w, g, lbg, ubg, lbw, ubw = [], [], [], [], [], []
    P = ca.SX.sym("p", 4)
    xs = [ca.SX.sym(f"x{k}", 4) for k in range(N + 1)]
    us = [ca.SX.sym(f"u{k}", 1) for k in range(N)]
    J: Any = 0
    g.append(xs[0] - P)
    for k in range(N):
        e = xs[k] - xr
        J += DT * (ca.mtimes([e.T, Qc, e]) + 0.1 * us[k] ** 2)
        g.append(F(xs[k], us[k]) - xs[k + 1])
    e = xs[N] - xr
    J += 5.0 * ca.mtimes([e.T, Qc, e])
    for k in range(N):
        w += [xs[k], us[k]]
        lbw += [-np.inf] * 4 + [-2.0]
        ubw += [np.inf] * 4 + [2.0]
    w.append(xs[N])
    lbw += [-np.inf] * 4
    ubw += [np.inf] * 4
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": P}
    lbg = ubg = [0.0] * (4 * (N + 1))
    solvers = {
        "CasADi IPOPT (warm)": ca.nlpsol("ip", "ipopt", nlp, cast(Any, {
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.tol": ipopt_tol(1e-6),
            "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6})),
        "CasADi sqpmethod+qrqp": ca.nlpsol("sq", "sqpmethod", nlp, cast(Any, {
            "qpsol": "qrqp", "print_time": False, "print_header": False,
            "print_iteration": False, "print_status": False,
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                              "error_on_fail": False},
            "tol_pr": 1e-6, "tol_du": 1e-6})),
    }

    def plant(x, u):
        return integrate(lambda xx, uu: pendulum_ode(xx, 0.9 * uu), x, u, DT, "rk4", 4)

    out: dict[str, Any] = {}
    for name, solver in solvers.items():
        rng = np.random.default_rng(0)
        x = np.array([np.pi - 0.5, 0.0, 0.3, 0.0])
        sol = solver(x0=0, p=x, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        times, its, u0s = [], [], []
        for k in range(steps):
            uopt = float(sol["x"][4])
            if states is not None:
                x = states[k]
            else:
                x = plant(x, np.array([uopt])) + 0.02 * rng.standard_normal(4)
            wv = np.array(sol["x"]).ravel()
            shifted = np.concatenate([wv[5:], wv[-4:]])  # shift by one stage (x, u)
            shifted = np.concatenate([shifted[: 5 * N], wv[-4:]])
            t = time.perf_counter()
            sol = solver(x0=shifted, p=x, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg,
                         lam_x0=sol["lam_x"], lam_g0=sol["lam_g"])
            times.append(time.perf_counter() - t)
            its.append(solver.stats().get("iter_count", np.nan))
            u0s.append(float(sol["x"][4]))
        out[name] = {"times": np.array(times), "iters": np.array(its, float),
                     "kkt": np.array([np.nan]), "fails": 0, "u": np.array(u0s)}
        if u_ref is not None:
            out[name]["max_u_diff"] = float(np.abs(np.array(u0s) - u_ref[:, 0]).max())
    return out


def cases() -> list[tuple[str, Callable[[], Any]]]:
    """The benchmark scenarios as (name, callable) pairs."""
    return [
        ("pendulum N=20", lambda: bench_pendulum(20)),
        ("pendulum N=50", lambda: bench_pendulum(50)),
        ("pendulum N=100", lambda: bench_pendulum(100)),
        ("ship N=140", lambda: bench_ship(140)),
        ("per-iteration scaling", bench_scaling),
        ("casadi pendulum N=20", lambda: bench_casadi(20)),
        ("casadi pendulum N=50", lambda: bench_casadi(50)),
        ("casadi pendulum N=100", lambda: bench_casadi(100)),
    ]


def _loop_rows(case: str, r: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for m in ("InPASQP", "ActiveSetSQP"):
        rr = r[m]
        rows.append({
            "case": case, "library": f"controllers.{m}",
            "median_s": float(np.median(rr["times"])), "p95_s": float(np.percentile(rr["times"],
                                                                                       95)),
            "ok": rr["fails"] == 0,
            "note": (f"mean {rr['times'].mean() * 1e3:.2f} ms/step, "
                     f"QP solves/step {rr['iters'].mean():.2f}, SQP iterations/step "
                     f"{rr['sqp_iters'].mean():.2f}, max ||Lambda|| {rr['kkt'].max():.1e}, "
                     f"not converged {rr['fails']}"),
        })
    return rows


PENDULUM_N = (20, 50, 100)


def _numpy_path_rows(case: str, N: int, steps: int) -> list[dict[str, Any]]:
    """The same loops with the compiled kernels switched off (the NumPy reference path)."""
    if not compiled.enabled():
        return [{"case": case, "library": "controllers (compiled kernels)", "median_s": None,
                 "p95_s": None, "ok": False,
                 "note": "numba not installed or ROBUSTSETS_JIT=0: every row above is the "
                         "NumPy path"}]
    with compiled.disabled():
        rows = _loop_rows(case, bench_pendulum(N, steps))
    for row in rows:
        row["library"] += " (NumPy path, ROBUSTSETS_JIT=0)"
    return rows


def _ratio_note(inpa: float, others: dict[str, float | None]) -> str:
    """'InPA/X = t_InPA / t_X' for each peer (below 1: InPA-SQP is faster)."""
    parts = []
    for name, t in others.items():
        if t:
            parts.append(f"InPA/{name} {inpa / t:.2f} (speed-up {t / inpa:.2f}x)")
    return "; ".join(parts)


#: largest difference of an input from InPA-SQP's at the same state that counts as "the
#: same input" (issue 18's accuracy target)
AGREE = 1e-6


def pendulum_comparison(N: int, steps: int) -> tuple[dict[str, Any], dict[str, Any] | str]:
    """Our two methods and the CasADi peers on the same closed-loop scenario at one N:
    the peers solve at the states InPA-SQP's loop measured, so their inputs compare."""
    r = bench_pendulum(N, steps)
    return r, bench_casadi(N, steps, states=r["InPASQP"]["x"], u_ref=r["InPASQP"]["u"])


def _ship_peers(r: dict[str, Any]) -> list[dict[str, Any]]:
    """CasADi sqpmethod+qrqp and warm IPOPT on the ship problem (bench/_casadi_ocp.py) at
    the states InPA-SQP's loop measured, both first solving from the off-line solution."""
    from bench._casadi_ocp import peer_loops, stacked

    case, inpa, init = "ship MPC step N=140", r["InPASQP"], r["init"]
    peers = peer_loops(r["ocp"], inpa["x"], init.x[0], stacked(init.x, init.u), 1e-6)
    if isinstance(peers, str):
        return [{"case": case, "library": "casadi", "median_s": None, "p95_s": None,
                 "ok": False, "note": peers}]
    rows = []
    for name, rr in peers.items():
        d = float(np.abs(rr["u"] - inpa["u"]).max())
        rows.append({"case": case, "library": name, "median_s": float(np.median(rr["times"])),
                     "p95_s": float(np.percentile(rr["times"], 95)),
                     "ok": bool(d <= AGREE and rr["fails"] == 0), "max_u_diff": d,
                     "note": f"iterations/step {np.nanmean(rr['iters']):.2f}; not converged "
                             f"{rr['fails']}; at InPA-SQP's states, max |u0 - u0(InPA)| "
                             f"{d:.1e} ({'agrees' if d <= AGREE else 'DISAGREES'} to "
                             f"{AGREE:g}){tol_note(name, 1e-6)}"})
    return rows


def _pendulum_steps(N: int, quick: bool) -> int:
    """Closed-loop steps of the pendulum rows: 40, or 15 in quick mode except at N = 20."""
    return 15 if quick and N != 20 else 40


def run(quick: bool = False) -> list[dict[str, Any]]:
    """Benchmark rows for ``python -m bench`` (see the module docstring)."""
    rows: list[dict[str, Any]] = []
    for N in PENDULUM_N:
        steps = _pendulum_steps(N, quick)
        r, casadi = pendulum_comparison(N, steps)
        case = f"pendulum MPC step N={N}"
        loop = _loop_rows(case, r)
        t_inpa = loop[0]["median_s"]
        others: dict[str, float | None] = {"SQP": loop[1]["median_s"]}
        peer_rows: list[dict[str, Any]] = []
        if isinstance(casadi, str):
            peer_rows.append({"case": case, "library": "casadi", "median_s": None,
                              "p95_s": None, "ok": False, "note": casadi})
        else:
            for m, rr in casadi.items():
                med = float(np.median(rr["times"]))
                others["IPOPT" if "IPOPT" in m else "sqpmethod"] = med
                d = rr["max_u_diff"]
                peer_rows.append({"case": case, "library": m, "median_s": med,
                                  "p95_s": float(np.percentile(rr["times"], 95)),
                                  "ok": bool(d <= AGREE), "max_u_diff": d,
                                  "note": f"iterations/step {np.nanmean(rr['iters']):.2f}; "
                                          f"at InPA-SQP's states, max |u0 - u0(InPA)| {d:.1e} "
                                          f"({'agrees' if d <= AGREE else 'DISAGREES'} to "
                                          f"{AGREE:g}){tol_note(m, 1e-6)}"})
        loop[0]["note"] += "; " + _ratio_note(t_inpa, others)
        rows += loop + peer_rows + _numpy_path_rows(case, N, steps)
    rs = bench_ship(140, 10 if quick else 20)
    ship = _loop_rows("ship MPC step N=140", rs)
    peers = _ship_peers(rs)
    ship[0]["note"] += "; " + _ratio_note(
        ship[0]["median_s"], {"SQP": ship[1]["median_s"],
                              **{p["library"].split()[1]: p["median_s"] for p in peers}})
    rows += ship + peers
    sc = bench_scaling()
    for N, t, t2, (cold, warm, warm_sqp) in zip(sc["N"], sc["per_iteration"],
                                                 sc["per_sqp_iteration"], sc["solves"],
                                                 strict=True):
        rows.append({"case": f"pendulum time per QP solve N={N}", "library": "controllers",
                     "median_s": float(t), "p95_s": None, "ok": True,
                     "note": (f"{t / N * 1e6:.1f} us/stage per QP solve, {t2 * 1e3:.2f} ms per "
                              f"SQP iteration; exponent {sc['exponent']:.2f} "
                              f"(SQP iteration {sc['exponent_sqp']:.2f}); re-solve {warm} QP "
                              f"solves, {warm_sqp} SQP iterations, from the lifted cold "
                              f"start's solution ({cold} QP solves)")})
    return rows


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    print("## InPA-SQP vs active-set SQP (same formulation, tol 1e-6 on ||Lambda||)\n")
    print(f"compiled kernels (numba): {'on' if compiled.enabled() else 'off'}\n")
    print("Both methods start from the same off-line k = 0 solution; SQP gets the shifted "
          "solution rolled out from the measured state, InPA-SQP the shifted solution plus "
          "its NE correction.\n")
    print("| case / method | median ms/step | p95 ms/step | mean QP solves | mean SQP its | "
          "max ||Lambda|| | not converged |")
    print("|---|---|---|---|---|---|---|")
    ratios: dict[str, dict[str, float | None]] = {}
    for N in PENDULUM_N:
        r, casadi = pendulum_comparison(N, _pendulum_steps(N, quick))
        for m in ("InPASQP", "ActiveSetSQP"):
            print(_row(f"pendulum N={N} {m}", r[m]))
        t_inpa = float(np.median(r["InPASQP"]["times"]))
        others: dict[str, float | None] = {"SQP": float(np.median(r["ActiveSetSQP"]["times"])),
                                           "IPOPT": None, "sqpmethod": None}
        if isinstance(casadi, str):
            print(f"| pendulum N={N} CasADi | {casadi} | | | | | |")
        else:
            for m, rr in casadi.items():
                t = rr["times"] * 1e3
                others["IPOPT" if "IPOPT" in m else "sqpmethod"] = float(np.median(rr["times"]))
                print(f"| pendulum N={N} {m} | {np.median(t):.2f} | {np.percentile(t, 95):.2f} | "
                      f"{np.nanmean(rr['iters']):.2f} | | n/a | |")
        ratios[f"pendulum N={N}"] = {k: (v / t_inpa if v else None) for k, v in others.items()}
        sys.stdout.flush()
    r = bench_ship(140, 10 if quick else 20)
    for m in ("InPASQP", "ActiveSetSQP"):
        print(_row(f"ship N=140 {m}", r[m]))
    off = r["offline"]
    print(f"\nship k = 0 off-line solve: {off['seconds']:.1f} s, {off['iterations']} QP solves, "
          f"{off['sqp_iterations']} SQP iterations (untimed in the table)")
    ratios["ship N=140"] = {"SQP": float(np.median(r["ActiveSetSQP"]["times"])
                                         / np.median(r["InPASQP"]["times"])),
                            "IPOPT": None, "sqpmethod": None}
    print("\n| case | speed-up over SQP (target >= 1.7 pendulum, >= 3.8 ship) | "
          "over IPOPT warm (target > 1) | over sqpmethod+qrqp (target >= 0.5) |\n|---|---|---|---|")

    def fmt(v: float | None) -> str:
        return f"{v:.2f}x" if v else "n/a"

    for k, v in ratios.items():
        print(f"| {k} | {fmt(v['SQP'])} | {fmt(v['IPOPT'])} | {fmt(v['sqpmethod'])} |")
    print("\n(speed-up = median time of the other method / median time of InPA-SQP)")
    sys.stdout.flush()
    sc = bench_scaling()
    print("\n## Time per iteration vs N (pendulum, InPASQP, warm re-solve, best of 3)\n")
    print("| N | ms/QP solve | us/stage per QP solve | ms/SQP iteration |\n|---|---|---|---|")
    for N, t, t2 in zip(sc["N"], sc["per_iteration"], sc["per_sqp_iteration"], strict=True):
        print(f"| {N} | {t * 1e3:.2f} | {t / N * 1e6:.1f} | {t2 * 1e3:.2f} |")
    print(f"\nfitted log-log exponent: {sc['exponent']:.2f} per QP solve, "
          f"{sc['exponent_sqp']:.2f} per SQP iteration")


if __name__ == "__main__":
    main()
