"""The computations behind ``robustsets mrpi|maxrpi|mria|roa|nstep|template``: one runner
per problem kind.

A runner takes a validated :class:`cases.problems.Problem`, calls the library function
that the problem kind names (``robustsets.mrpi``, ``robustsets.max_rpi``,
``robustsets.mria``, ``controllers.OptimizationFreeController``,
``robustsets.n_step_controllable_set``, ``robustsets.rpi_template``) and returns a
:class:`ProblemResult`: the computed set, the diagnostics the command prints, and the
sets drawn behind it in the picture.  The command line (:mod:`cases.cli`) does the
parsing, printing and file writing; nothing here prints or writes files.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

import robustsets
from controllers import OptimizationFreeController
from robustsets import Polytope, ProjectedPolytope, Zonotope
from robustsets.errors import FileFormatError
from robustsets.invariance.mrpi import MRPI_REPRESENTATIONS
from robustsets.invariance.reach import REPRESENTATIONS as NSTEP_REPRESENTATIONS
from robustsets.projection import METHODS as PROJECTION_METHODS
from robustsets.validation import check_choice

from .problems import AnySet, Problem

__all__ = ["ProblemResult", "RUNNERS", "TITLES", "run_problem", "check_options",
           "check_option_values", "diagnostics_dict", "cartesian_product", "rpi_margin"]

#: the keywords a problem file may not set: the command line sets them
_COMMAND_LINE_KEYWORDS = ("progress", "return_diagnostics")

#: short name of each command's result, used as plot title and legend entry
TITLES = {
    "mrpi": "mRPI approximation F", "maxrpi": "maximal RPI set O",
    "mria": "MRIA", "roa": "region of attraction",
    "nstep": "N-step controllable set", "template": "template RPI set",
}

#: the options whose values are names, and the names the library knows
_CHOICES: dict[str, dict[str, tuple[str, ...]]] = {
    "mrpi": {"representation": MRPI_REPRESENTATIONS},
    "nstep": {"method": ("recursive", "lifted"), "representation": NSTEP_REPRESENTATIONS,
              "projection": PROJECTION_METHODS},
}


@dataclass
class ProblemResult:
    """What a problem runner computed.

    Attributes
    ----------
    set
        The computed set: a :class:`~robustsets.Polytope`, or what the library returns
        for the options given (a :class:`~robustsets.Zonotope` from ``mrpi`` with
        ``representation="zonotope"``, a :class:`~robustsets.ProjectedPolytope` from
        ``nstep`` with ``representation="implicit"``).
    diagnostics
        Printable name -> value pairs (iterations, convergence, sizes), in print order.
    context
        ``(set, label, style)`` triples drawn behind the result (constraints, W).
    seconds
        Wall time of the library call.
    """

    set: AnySet
    diagnostics: dict[str, Any]
    context: list[tuple[AnySet, str, dict[str, Any]]] = field(default_factory=list)
    seconds: float = 0.0


def check_options(func: Callable[..., Any], fname: str, options: dict[str, Any], path: Path,
                  reserved: Sequence[str]) -> None:
    """Refuse problem-file options that ``func`` does not take as keywords.

    Parameters
    ----------
    func
        The library function (or class) the options are passed to.
    fname
        Its name, for the message.
    options
        The ``options`` object of the problem file.
    path
        The problem file, for the message.
    reserved
        Keywords that are fields of the problem (``A``, ``W``, ...), not options.

    Raises
    ------
    FileFormatError
        Naming the file and the field ``options.<key>`` and listing the known keywords.
    """
    params = inspect.signature(func).parameters
    allowed = [n for n, p in params.items()
               if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and n not in reserved
               and n not in _COMMAND_LINE_KEYWORDS]
    for key in options:
        if key in _COMMAND_LINE_KEYWORDS:
            raise FileFormatError(f"{path.name}: field 'options.{key}': set by the command "
                                  "line (--progress), not by the problem file")
        if key in reserved:
            raise FileFormatError(f"{path.name}: field 'options.{key}': set it as a field of "
                                  "the problem, not as an option")
        if key not in allowed:
            raise FileFormatError(f"{path.name}: field 'options.{key}': {fname}() has no "
                                  f"keyword {key!r}; known: {', '.join(allowed) or 'none'}")


def check_option_values(kind: str, options: dict[str, Any], path: Path) -> None:
    """Refuse option values the library does not know, naming ``options.<key>``.

    Parameters
    ----------
    kind
        The problem kind (``"mrpi"``, ``"nstep"``, ...).
    options
        The ``options`` object of the problem file.
    path
        The problem file, for the message.

    Raises
    ------
    FileFormatError
        A name-valued option (``representation``, ``method``, ``projection``) outside the
        names the library function accepts, or an ``order`` that is not a number >= 1.

    Notes
    -----
    The accepted names are the library's own constants (``MRPI_REPRESENTATIONS``,
    ``REPRESENTATIONS`` of :mod:`robustsets.invariance.reach`, ``projection.METHODS``),
    so the two cannot drift apart.  O(number of options).
    """
    for key, names in _CHOICES.get(kind, {}).items():
        if key in options and options[key] not in names:
            raise FileFormatError(f"{path.name}: field 'options.{key}': expected one of "
                                  f"{', '.join(repr(n) for n in names)}; got {options[key]!r}")
    if kind == "mrpi" and options.get("order") is not None:
        o = options["order"]
        if isinstance(o, bool) or not isinstance(o, (int, float)) or not o >= 1:
            raise FileFormatError(f"{path.name}: field 'options.order': expected a number >= 1 "
                                  f"(generators per dimension of the reduced zonotope); got "
                                  f"{o!r}")


def rpi_margin(S: Polytope, A: np.ndarray, W: Polytope | Zonotope | None) -> float:
    r"""Largest violation of ``A S ⊕ W ⊆ S`` over the rows of S (<= 0 means RPI).

    Parameters
    ----------
    S
        The candidate set ``{x : H x <= h}`` (its stored rows are used).
    A
        The state matrix of ``x+ = A x + w``.
    W
        The disturbance set, or None for ``x+ = A x``.

    Returns
    -------
    float
        :math:`\max_i \left(h_S(A^\top H_i) + h_W(H_i) - h_i\right) / \max(1, |h_i|)`,
        an independent certificate of the computed set (the library's own check uses
        the same inequalities but is run inside the call).

    Notes
    -----
    One support LP on S per row and one support evaluation of W per row: r LPs for
    r rows.  No vertex enumeration.
    """
    H, h = S.hrep(minimal=False)[:2]
    if H.shape[0] == 0:
        return 0.0
    lhs = np.asarray(S.support(H @ A), dtype=float)
    if W is not None:
        lhs = lhs + np.asarray(W.support(H), dtype=float)
    return float(np.max((lhs - h) / np.maximum(1.0, np.abs(h))))


def diagnostics_dict(result: Any) -> dict[str, Any]:
    """The printable fields of a library result object, as a flat dict.

    Parameters
    ----------
    result
        A result dataclass (``MRPIResult``, ``MaxRPIResult``, ``MRIAResult``).

    Returns
    -------
    dict
        Field name (underscores as spaces) -> value, ``status``, ``converged`` and
        ``iterations`` first; sets, long histories and large arrays are left out (the
        command prints numbers, not iterates).
    """
    items = [(k, getattr(result, k)) for k in result.__dataclass_fields__]
    first = ("status", "converged", "iterations")
    items.sort(key=lambda kv: first.index(kv[0]) if kv[0] in first else len(first))
    out: dict[str, Any] = {}
    for k, v in items:
        sets = (Polytope, Zonotope, ProjectedPolytope)
        if isinstance(v, (list, tuple)) and (len(v) > 6 or any(
                isinstance(e, (*sets, np.ndarray)) for e in v)):
            continue
        if isinstance(v, sets) or (isinstance(v, np.ndarray) and v.size > 8):
            continue
        out[k.replace("_", " ")] = v
    return out


def cartesian_product(P: Polytope, Q: Polytope) -> Polytope:
    r"""The Cartesian product :math:`P \times Q`.

    Parameters
    ----------
    P, Q
        Polytopes of dimensions p and q.

    Returns
    -------
    Polytope
        :math:`\{(x, y) : x \in P, y \in Q\}` in dimension p + q.

    Notes
    -----
    Uses the H-representations of both, stacked block-diagonally (equalities likewise);
    no vertex enumeration.  Cost: O((m_P + m_Q)(p + q)) to assemble.
    """
    Ap, bp, Aq, bq = P.A, P.b, Q.A, Q.b
    A = np.block([[Ap, np.zeros((Ap.shape[0], Q.dim))], [np.zeros((Aq.shape[0], P.dim)), Aq]])
    b = np.concatenate([bp, bq])
    Ep, ep, Eq, eq = P.Aeq, P.beq, Q.Aeq, Q.beq
    if Ep.shape[0] or Eq.shape[0]:
        Aeq = np.block([[Ep, np.zeros((Ep.shape[0], Q.dim))],
                        [np.zeros((Eq.shape[0], P.dim)), Eq]])
        return Polytope.from_hrep(A, b, Aeq=Aeq, beq=np.concatenate([ep, eq]))
    return Polytope.from_hrep(A, b)


def _mrpi(pb: Problem, progress: bool) -> ProblemResult:
    v = pb.values
    check_options(robustsets.mrpi, "mrpi", pb.options, pb.path, ("A", "W", "epsilon"))
    check_option_values("mrpi", pb.options, pb.path)
    F, res = cast("tuple[Polytope | Zonotope, Any]", robustsets.mrpi(
        v["A"], v["W"], epsilon=v["epsilon"], progress=progress, return_diagnostics=True,
        **pb.options))
    return ProblemResult(F, diagnostics_dict(res), [(v["W"], "W", {"alpha": 0.5})])


def _maxrpi(pb: Problem, progress: bool) -> ProblemResult:
    v = pb.values
    check_options(robustsets.max_rpi, "max_rpi", pb.options, pb.path, ("A", "X", "W"))
    A, X = v["A"], v["X"]
    if v["B"] is not None:
        A = A + v["B"] @ v["K"]
    if v["U"] is not None:
        X = X & v["U"].preimage(v["K"])
    rho = float(max(abs(np.linalg.eigvals(A)))) if A.size else 0.0
    O_, res = cast("tuple[Polytope, Any]", robustsets.max_rpi(
        A, X, v["W"], progress=progress, return_diagnostics=True, **pb.options))
    diag = {"spectral radius of the loop": rho, **diagnostics_dict(res)}
    return ProblemResult(O_, diag, [(X, "X (constraints)", {"alpha": 0.25})])


def _mria(pb: Problem, progress: bool) -> ProblemResult:
    v = pb.values
    check_options(robustsets.mria, "mria", pb.options, pb.path,
                  ("A_L", "C", "W", "V", "F", "G", "BM", "tol"))
    kw = {"keep_history": False, **pb.options}   # the command prints, it keeps no iterates
    G, res = cast("tuple[Polytope, Any]", robustsets.mria(
        v["A_L"], v["C"], v["W"], v["V"], F=v["F"], G=v["G"], BM=v["BM"], tol=v["tol"],
        progress=progress, return_diagnostics=True, **kw))
    diag = diagnostics_dict(res)
    hd = np.asarray(res.hausdorff, dtype=float)
    if hd.size:
        diag["last Hausdorff change"] = float(hd[-1])
    return ProblemResult(G, diag, [])


def _roa(pb: Problem, progress: bool) -> ProblemResult:
    # the controller's construction has no progress bar: ``progress`` is not used
    v = pb.values
    Omega = v["Omega"] if v["Omega"] is not None else cartesian_product(v["U"], v["X"])
    check_options(OptimizationFreeController, "OptimizationFreeController", pb.options,
                  pb.path, ("A", "B", "K", "W", "Omega", "N", "terminal_set"))
    ctrl = OptimizationFreeController(v["A"], v["B"], v["K"], v["W"], Omega, v["N"],
                                      terminal_set=v["terminal_set"], **pb.options)
    R = ctrl.region_of_attraction()
    diag: dict[str, Any] = {
        "horizon N": v["N"],
        "spectral radius of A + B K": float(ctrl.spectral_radius),
        "terminal set inequalities": int(ctrl.terminal_set.A.shape[0]),
    }
    m = v["B"].shape[1]
    Xc = v["X"] if v["X"] is not None else Omega.project(list(range(m, m + R.dim)))
    return ProblemResult(R, diag, [(Xc, "X (state constraints)", {"alpha": 0.2})])


def _nstep(pb: Problem, progress: bool) -> ProblemResult:
    v = pb.values
    check_options(robustsets.n_step_controllable_set, "n_step_controllable_set", pb.options,
                  pb.path, ("A", "B", "X", "U", "target", "N", "W"))
    check_option_values("nstep", pb.options, pb.path)
    opts = pb.options
    if (opts.get("representation") == "implicit" and opts.get("method", "recursive")
            == "recursive" and v["W"] is not None):
        raise FileFormatError(
            f"{pb.path.name}: field 'options.representation': \"implicit\" with the "
            "closed-loop recursion (method \"recursive\") has no implicit form under a "
            "disturbance W; use method \"lifted\" (open loop) or representation \"polytope\"")
    K, res = robustsets.n_step_controllable_set(
        v["A"], v["B"], v["X"], v["U"], v["target"], v["N"], v["W"], progress=progress,
        return_diagnostics=True, **opts)
    diag = diagnostics_dict(res)
    diag["steps N"] = v["N"]
    diag["method"] = opts.get("method", "recursive")
    diag["returned"] = type(K).__name__
    return ProblemResult(K, diag, [(v["X"], "X (constraints)", {"alpha": 0.2}),
                                   (v["target"], "target", {"alpha": 0.5})])


def _template(pb: Problem, progress: bool) -> ProblemResult:
    # one LP: there is nothing to show progress of; ``progress`` is not used
    v = pb.values
    check_options(robustsets.rpi_template, "rpi_template", pb.options, pb.path,
                  ("A", "W", "template"))
    A, W = v["A"], v["W"]
    S, res = robustsets.rpi_template(A, W, template=v["template"], return_diagnostics=True,
                                     **pb.options)
    diag = diagnostics_dict(res)
    diag["template directions"] = int(res.template.shape[0])
    diag["template"] = "given in the file" if v["template"] is not None else \
        "modal template of A"
    excess, tol = rpi_margin(S, A, W), S.tolerance.feasibility
    diag["independent RPI check"] = (
        f"{'passed' if excess <= tol else 'FAILED'}: largest relative excess of "
        f"h_S(A^T t_i) + h_W(t_i) over c_i is {excess:.3g} (tolerance {tol:g}; "
        f"{int(res.template.shape[0])} LPs)")
    return ProblemResult(S, diag, [(W, "W", {"alpha": 0.5})])


#: the runner of each computing command
RUNNERS: dict[str, Callable[[Problem, bool], ProblemResult]] = {
    "mrpi": _mrpi, "maxrpi": _maxrpi, "mria": _mria, "roa": _roa, "nstep": _nstep,
    "template": _template,
}


def run_problem(problem: Problem, *, progress: bool = False) -> ProblemResult:
    """Run the computation a problem file describes.

    Parameters
    ----------
    problem
        A validated problem (:func:`cases.problems.load_problem`) of kind ``"mrpi"``,
        ``"maxrpi"``, ``"mria"``, ``"roa"``, ``"nstep"`` or ``"template"``.
    progress
        Show the library's progress bar on standard error (mrpi, max_rpi, mria,
        n_step_controllable_set).

    Returns
    -------
    ProblemResult
        The set, its diagnostics, the sets drawn behind it and the wall time.

    Raises
    ------
    InvalidInputError
        For a problem kind without a runner (``"verify"`` runs through
        :func:`controllers.verification.verify_problem`).
    FileFormatError
        For an option the library function does not take, or an option value it does
        not know.

    Notes
    -----
    The library errors (``NotConvergedError``, ``UnstableSystemError``,
    ``InfeasibleError``) pass through unchanged; the command line maps them to exit
    code 1.
    """
    runner = RUNNERS[check_choice("problem", problem.kind, RUNNERS, where="run_problem")]
    t0 = time.perf_counter()
    out = runner(problem, progress)
    out.seconds = time.perf_counter() - t0
    return out
