"""What the command line prints: diagnostics, set summaries, verification reports
(cases.cli)."""

from __future__ import annotations

from typing import Any, TextIO

import numpy as np

import robustsets


def fmt(x: Any) -> str:
    if isinstance(x, (float, np.floating)):
        return f"{float(x):.6g}"
    if isinstance(x, np.ndarray) and x.ndim == 1 and x.size and np.issubdtype(x.dtype, np.number):
        return "[" + ", ".join(f"{float(v) + 0.0:.6g}" for v in x) + "]"
    if isinstance(x, np.ndarray):
        return np.array2string(x + 0.0, precision=4, separator=", ")
    return str(x)


def print_diagnostics(diag: dict[str, Any], stream: TextIO) -> None:
    width = max((len(k) for k in diag), default=0)
    for k, v in diag.items():
        stream.write(f"  {k:<{width}}  {fmt(v)}\n")


#: vertices and volume of a Polytope known by inequalities are printed up to this
#: dimension (a vertex enumeration the caller did not ask for beyond it)
SUMMARY_VERTEX_MAX_DIM = 3


def _box_text(lo: Any, hi: Any) -> str:
    pairs = zip(np.asarray(lo), np.asarray(hi), strict=True)
    return " x ".join(f"[{a + 0.0:.6g}, {b + 0.0:.6g}]" for a, b in pairs)


def set_summary(P: Any) -> dict[str, Any]:
    """The size of a computed set, by its type, without building another representation.

    Polytope: inequalities, and vertices and volume when its vertices are known or it
    has at most :data:`SUMMARY_VERTEX_MAX_DIM` dimensions; Zonotope: generators and order
    (closed form); ProjectedPolytope: lifted dimension and rows (the explicit projection
    is not formed).  Every bounded set: its bounding box (2n LPs, closed form for a
    Zonotope).
    """
    info: dict[str, Any] = {"set type": type(P).__name__, "dimension": P.dim}
    if P.is_empty:
        info["empty"] = True
        return info
    if isinstance(P, robustsets.Zonotope):
        info["generators"] = int(P.num_generators)
        info["order (generators per dimension)"] = float(P.order)
    elif isinstance(P, robustsets.ProjectedPolytope):
        info["lifted dimension"] = int(P.lifted_dim)
        info["lifted inequalities"] = int(P.num_rows)
        info["explicit projection"] = "not formed (ProjectedPolytope.to_polytope forms it)"
    else:
        info["inequalities"] = int(P.A.shape[0])
    if not P.is_bounded:
        info["bounded"] = False
        return info
    if isinstance(P, robustsets.Polytope) and (P.has_vrep or P.dim <= SUMMARY_VERTEX_MAX_DIM):
        info["vertices"] = int(P.vertices.shape[0])
        info["volume"] = float(P.volume())
    lo, hi = P.bounding_box()
    info["bounding box"] = _box_text(lo, hi)
    return info


def jsonable(x: Any) -> Any:
    """``x`` with numpy values as JSON numbers and lists, anything else unknown as text."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if np.isfinite(v) else str(v)
    if x is None or isinstance(x, str):
        return x
    return str(x)


def margin(m: float, tol: float) -> str:
    """A constraint margin rounded at the feasibility tolerance ``tol``: margins within
    ``tol`` of zero print as 0 (they count as satisfied)."""
    if not np.isfinite(m):
        return str(m)
    decimals = max(0, int(-np.floor(np.log10(tol))))
    r = round(m, decimals) + 0.0
    return "0" if r == 0 else f"{r:.4g}"


def percent(count: int, total: int) -> str:
    return f"{count} of {total} ({100.0 * count / total:.4g} %)" if total else "0 of 0"


def verify_summary(rep: Any, tol: float) -> dict[str, str]:
    """What ``robustsets verify`` prints: counts say 'k of n', margins are rounded at the
    feasibility tolerance, times carry their unit."""
    trials, steps = int(rep.trials), int(rep.steps)
    vsteps = int(np.sum(rep.violating_steps))
    out = {
        "closed loops": f"{trials} trials of {steps} steps (seed {rep.seed}, batches of "
                        f"{rep.batch_size}, backend {rep.backend})",
        "violating trials": percent(rep.violating_trials, trials),
        "violating steps": percent(vsteps, trials * steps),
        "smallest constraint margin": f"{margin(rep.min_margin, tol)} "
                                      f"(rounded at the feasibility tolerance {tol:g}; "
                                      "negative = violated)",
    }
    if rep.has_target:
        reached = rep.reach_step[rep.reach_step >= 0]
        out["trials reaching the target set"] = percent(int(reached.size), trials)
        if reached.size:
            out["steps to reach the target"] = (f"median {float(np.median(reached)):g}, "
                                                f"max {int(reached.max())}")
    out["saved failing trials"] = str(len(rep.failures))
    out["time"] = f"{rep.seconds:.3g} s ({trials / rep.seconds:.4g} trials/s)" \
        if rep.seconds > 0 else f"{rep.seconds:.3g} s"
    return out
