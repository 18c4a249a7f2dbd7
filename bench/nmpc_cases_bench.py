"""Benchmark of the chapter 2-3 NMPC case studies: solve time per MPC step.

Each row is one (case, solver) closed loop; ``median_s``/``p95_s`` are over the MPC
steps of the loop (per-step medians over repeated identical runs, the protocol of
:func:`cases.nmpc_common.step_times`), the first (off-line) solve excluded.  ``ok``
records the verification: both chapter-2 solvers give the same closed loop (and the
case's constraint holds); the SciPy SLSQP reference is timed on the same problems as
a peer.  The DC/DC rows state the per-step time against the 150 µs / 300 µs sampling
budgets of 3.1.  For every case's loop CasADi sqpmethod+qrqp and warm
IPOPT solve the same per-step problem (bench/_casadi_ocp.py) at the states InPA-SQP's
loop measured, after that loop; their rows say the largest difference of their input
from InPA-SQP's, and InPA-SQP's row the ratios of the medians.

Every model's compiled kernels are built (or loaded from the disk cache) and every solver
has run once before its timed loop (:func:`bench._nmpc_warm.warm_kernels` and an untimed
run), so no numba compile falls inside a timed step.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from bench._casadi_ocp import tol_note
from bench._nmpc_warm import warm_kernels

#: largest difference of an applied input from InPA-SQP's that counts as "the same input"
AGREE = 1e-6


def _row(case: str, library: str, secs: np.ndarray | None, ok: bool, note: str) -> dict[str, Any]:
    if secs is None or len(secs) == 0:
        return {"case": case, "library": library, "median_s": None, "p95_s": None, "ok": ok,
                "note": note}
    return {"case": case, "library": library, "median_s": float(np.median(secs)),
            "p95_s": float(np.percentile(secs, 95)), "ok": ok, "note": note}


def _pendulum(quick: bool) -> list[dict[str, Any]]:
    from cases import inverted_pendulum as ip
    from cases.nmpc_common import step_times

    s = ip.PendulumSetup(steps=30 if quick else 150)
    ocp = ip.make_ocp(s)
    warm_kernels(ocp)
    reps = 1 if quick else 3
    out, runs = {}, {}
    for kind in ("sqp", "inpa"):
        runs[kind] = ip.simulate(s, kind, ocp)
        out[kind] = step_times(lambda kind=kind: ip.simulate(s, kind, ocp).log, reps)
    same = abs(runs["sqp"].cost - runs["inpa"].cost) <= 1e-4 * runs["sqp"].cost
    upright = bool(np.all(np.abs(runs["inpa"].x[:, 0] - np.pi) < np.pi / 2))
    rows = []
    for kind, lib in (("inpa", "robustsets InPASQP"), ("sqp", "robustsets ActiveSetSQP")):
        secs, its = out[kind]
        rows.append(_row(f"pendulum rho=1.4 delay=60ms N=20 ({s.steps} steps)", lib, secs[1:],
                         same and upright,
                         f"mean {np.mean(secs[1:]) * 1e3:.2f} ms/step (the thesis compares "
                         f"averages); mean iterations {np.mean(its[1:]):.2f}; total "
                         f"{np.sum(secs):.3f} s"))
    inpa = runs["inpa"]
    rows += _peer_rows(rows[0], ocp, inpa.x[:-1], inpa.u.reshape(len(inpa.u), -1), s.tol, {})
    return rows


def _ship(quick: bool) -> list[dict[str, Any]]:
    from cases import ship_steering as ss
    from cases.nmpc_common import step_times

    rows = []
    for ts in ("0.1min", "0.1s"):
        s = ss.ShipSetup(time_step=ts, N=70 if quick else 140, steps=4 if quick else 20)
        ocp = ss.make_ocp(s)
        warm_kernels(ocp)
        res, runs = {}, {}
        for kind in ("sqp", "inpa"):
            runs[kind] = ss.simulate(s, kind, ocp)
            res[kind] = step_times(lambda kind=kind, s=s, ocp=ocp: ss.simulate(s, kind, ocp).log,
                                   1 if quick else 2)
        same = abs(runs["sqp"].cost - runs["inpa"].cost) <= 1e-5 * max(runs["sqp"].cost, 1e-9)
        for kind, lib in (("inpa", "robustsets InPASQP"), ("sqp", "robustsets ActiveSetSQP")):
            secs, its = res[kind]
            rows.append(_row(f"ship steering T={ts} N={s.N} ({s.steps} steps)", lib, secs[1:],
                             same, f"mean iterations {np.mean(its[1:]):.2f}"))
        inpa = runs["inpa"]
        rows += _peer_rows(rows[-2], ocp, inpa.x[:-1], inpa.u, s.tol,
                           ss.GLOBALIZATIONS[s.globalization])
    return rows


def _peer_rows(inpa_row: dict[str, Any], ocp: Any, states: np.ndarray, u_ref: np.ndarray,
               tol: float, options: dict[str, str]) -> list[dict[str, Any]]:
    """CasADi sqpmethod+qrqp and warm IPOPT (bench/_casadi_ocp.py) at the states of
    InPA-SQP's closed loop (``states[k]``, where it applied ``u_ref[k]``), after that loop.

    Both first solve at ``states[0]`` from InPA-SQP's k = 0 solution (recomputed,
    untimed, with the case's ``options``), then step at ``states[1:]`` from their own
    shifted solutions; the InPA row's note gains the ratios of the medians."""
    from bench._casadi_ocp import peer_loops, stacked
    from controllers.nmpc import InPASQP

    case = inpa_row["case"]
    first = InPASQP(ocp, tol=tol, max_iter=1000, raise_on_failure=False, **options).solve(
        states[0])
    peers = peer_loops(ocp, states[1:], states[0], stacked(first.x, first.u), tol)
    if isinstance(peers, str):
        return [_row(case, "casadi", None, False, peers)]
    rows = [_peer_row(case, name, r, float(np.abs(r["u"] - u_ref[1:]).max()), "u0 - u0(InPA)",
                      tol) for name, r in peers.items()]
    _add_ratios(inpa_row, rows)
    return rows


def _peer_row(case: str, name: str, r: dict[str, Any], diff: float, label: str, tol: float,
              prefix: str = "") -> dict[str, Any]:
    """The row of one peer loop of :func:`bench._casadi_ocp.peer_loops` at our tolerance
    ``tol`` whose largest input difference from InPA-SQP's is ``diff`` (``label`` names
    that difference)."""
    return _row(case, name, r["times"], bool(diff <= AGREE and r["fails"] == 0),
                f"{prefix}iterations/step {np.nanmean(r['iters']):.2f}; not converged "
                f"{r['fails']}; at InPA-SQP's states, max |{label}| {diff:.1e} "
                f"({'agrees' if diff <= AGREE else 'DISAGREES'} to {AGREE:g})"
                f"{tol_note(name, tol)}")


def _add_ratios(inpa_row: dict[str, Any], peers: list[dict[str, Any]]) -> None:
    """InPA-SQP's row note gains "InPA/<peer> t_InPA / t_peer" for every timed peer row."""
    for peer in peers:
        if peer["median_s"] and inpa_row["median_s"]:
            inpa_row["note"] += (f"; InPA/{peer['library'].split()[1]} "
                                 f"{inpa_row['median_s'] / peer['median_s']:.2f}")


def _dcdc(quick: bool) -> list[dict[str, Any]]:
    from cases import dcdc_converter as dc

    rows = []
    for sampling in ("150us", "300us"):
        s = replace(dc.SCENARIOS["3.7"], sampling=sampling,
                    duration=6e-3 if quick else 20e-3,
                    load_steps=((0.0, 6.4), (2e-3 if quick else 5e-3, 1.6)))
        # simulate() builds its own problem: the same model, so building this one's kernels
        # writes the marker that lets the timed run's model load them at its first
        # evaluation (in the untimed k = 0 solve)
        warm_kernels(dc.make_ocp(s)[0])
        for kind, lib in (("inpa", "robustsets InPASQP"), ("sqp", "robustsets ActiveSetSQP")):
            dc.simulate(replace(s, duration=10 * dc.SAMPLING[sampling]), kind)  # warm-up
            run = dc.simulate(s, kind)
            secs = np.array(run.log.seconds[1:])
            ok = bool(np.max(run.peak[run.steady_state()]) <= 75.0 + 1e-6)
            budget = dc.SAMPLING[sampling]
            rows.append(_row(f"dcdc overload Ts={sampling} N=10", lib, secs, ok,
                             f"budget {budget*1e6:.0f} us: median/budget = "
                             f"{np.median(secs)/budget:.1f}x; over budget in "
                             f"{np.mean(secs > budget)*100:.0f}% of steps; "
                             f"mean iterations {np.mean(run.log.iterations[1:]):.2f}"))
            if kind == "inpa":
                inpa_run = run
        peers = _dcdc_peers(s, inpa_run, f"dcdc overload Ts={sampling} N=10")
        _add_ratios(rows[-2], peers)  # (rows[-2]: this sampling's InPA-SQP row)
        rows += peers
    return rows


def _dcdc_peers(s: Any, run: Any, case: str) -> list[dict[str, Any]]:
    """CasADi sqpmethod+qrqp and warm IPOPT on the DC/DC problem at the states InPA-SQP's
    loop measured (the observer's estimates), each warm-started from its own shifted
    solution, right after InPA-SQP's loop (not interleaved with it: the case's loop is
    one closed loop); the rows give the largest difference of the applied phase shift β
    from InPA-SQP's."""
    from bench._casadi_ocp import peer_loops
    from cases import dcdc_converter as dc

    ocp, u_nom = dc.make_ocp(s)
    states = np.column_stack([run.i_hat - 25.0, run.v_hat - dc.CONVERTER["Vref"]])
    peers = peer_loops(ocp, states[1:], states[0], None, s.tol)
    if isinstance(peers, str):
        return [_row(case, "casadi", None, False, peers)]
    budget = dc.SAMPLING[s.sampling]
    rows = []
    for name, r in peers.items():
        beta = np.clip(u_nom + r["u"][:, 0], 0.0, 1.0)
        diff = float(np.abs(beta - run.beta[1:]).max())
        rows.append(_peer_row(case, name, r, diff, "beta - beta(InPA)", s.tol,
                              f"budget {budget*1e6:.0f} us: median/budget = "
                              f"{np.median(r['times'])/budget:.1f}x; "))
    return rows


def _model_ship(quick: bool) -> list[dict[str, Any]]:
    from cases import model_ship as ms
    from cases.nmpc_common import SLSQPReference

    rows = []
    dur = 1.0 if quick else 5.0
    for c in ("nlmpc", "lmpc"):
        s = ms.ModelShipSetup(controller=c, duration=dur)
        ocp = ms.make_ocp(s)
        warm_kernels(ocp)
        ms.simulate(replace(s, duration=0.05), "inpa", ocp)  # warm-up (untimed)
        lp = ms.simulate(s, "inpa", ocp)
        ok = bool(np.all(np.abs(lp.delta) <= ms.DELTA_MAX + 1e-9) and all(lp.log.converged))
        case = f"model ship {c} N=7 Ts=10ms ({len(lp.delta)} steps)"
        rows.append(_row(case, "robustsets InPASQP",
                         np.array(lp.log.seconds[1:]), ok,
                         f"budget 10 ms; mean iterations {np.mean(lp.log.iterations[1:]):.2f}"))
        inpa_row = rows[-1]
        # the states InPA-SQP's solver saw (these scenarios have no observation delay; a
        # peer at other states would show as input disagreement in its row)
        seen = np.array([ms.to_mpc_state(lp.x[k]) for k in range(len(lp.delta))])
        # peer: SLSQP on the same sequence of states
        ref = SLSQPReference(ocp, tol=1e-12)
        secs, agree = [], True
        for k in range(1, min(len(lp.delta), 50)):
            t0 = time.perf_counter()
            r = ref.step(seen[k])
            secs.append(time.perf_counter() - t0)
            agree &= abs(float(r.u[0, 0]) - float(lp.delta[k])) < 1e-3
        rows.append(_row(case, "scipy SLSQP",
                         np.array(secs), bool(agree), "same states as the InPASQP loop; "
                         "u0 agreement within 1e-3 rad"))
        rows += _peer_rows(inpa_row, ocp, seen, lp.delta[:, None], s.tol, {})
    return rows


def run(quick: bool = False) -> list[dict[str, Any]]:
    """All rows of this benchmark (``quick``: short loops, single repeats)."""
    rows: list[dict[str, Any]] = []
    for part in (_pendulum, _ship, _dcdc, _model_ship):
        try:
            rows.extend(part(quick))
        except Exception as exc:  # a failing case is reported, not hidden
            rows.append({"case": part.__name__.strip("_"), "library": "robustsets",
                         "median_s": None, "p95_s": None, "ok": False,
                         "note": f"{type(exc).__name__}: {exc}"})
    return rows


if __name__ == "__main__":
    import sys

    for r in run(quick="--quick" in sys.argv):
        print(r)
