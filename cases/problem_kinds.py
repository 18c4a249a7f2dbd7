"""The problem kinds of the command line: which fields each problem file holds.

:data:`PROBLEM_KINDS` maps a kind (``"mrpi"``, ``"nstep"``, ...) to its
:class:`ProblemKind`: the fields in reading order (:class:`FieldSpec`: name, kind, symbolic
shape, whether required, default), the library call the fields feed and a check across
fields.  :mod:`cases.problems` reads and validates files against this table (and
re-exports its names); :func:`schema_markdown` renders it for docs/problem_files.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from robustsets.errors import FileFormatError

__all__ = ["FieldSpec", "ProblemKind", "PROBLEM_KINDS", "schema_markdown"]

@dataclass(frozen=True)
class FieldSpec:
    """One field of a problem kind.

    Attributes
    ----------
    name
        JSON key.
    kind
        ``"matrix"``, ``"set"``, ``"float"`` or ``"int"``.
    shape
        For a matrix, the symbolic shape ``(rows, cols)``; for a set, its symbolic
        dimension as a 1-tuple.  Symbols are bound at their first appearance (fields are
        read in order) and checked at every later one; ``"m+n"`` is a sum of symbols.
    required
        Whether the field must be present.
    doc
        One line for the schema documentation.
    positive
        For numbers: must be > 0 (floats) or >= 1 (ints).
    default
        The value of an optional field that the file leaves out.
    zonotope
        For a set: a :class:`~robustsets.Zonotope` is accepted too (the library uses
        the set through its support function only); otherwise a Polytope is required.
    """

    name: str
    kind: str
    shape: tuple[str, ...] = ()
    required: bool = True
    doc: str = ""
    positive: bool = False
    default: Any = None
    zonotope: bool = False


@dataclass(frozen=True)
class ProblemKind:
    """A problem kind: its fields, the library call it feeds and a cross-field check.

    Attributes
    ----------
    name
        The value of the file's ``problem`` key and the command that runs it.
    summary
        One line for the documentation.
    call
        The library call the fields feed, as text for the documentation.
    fields
        The fields, in reading order (symbols bind at their first appearance).
    check
        Optional check across fields: ``check(values, err)`` raises ``err(field, text)``.
    """

    name: str
    summary: str
    call: str
    fields: tuple[FieldSpec, ...]
    check: Callable[[dict[str, Any], Callable[[str, str], FileFormatError]], None] | None = None


def _check_maxrpi(values: dict[str, Any], err: Callable[[str, str], FileFormatError]) -> None:
    if (values.get("B") is None) != (values.get("K") is None):
        name = "B" if values.get("B") is None else "K"
        raise err(name, "'B' and 'K' go together (the loop x+ = (A + B K) x); give both or neither")
    if values.get("U") is not None and values.get("K") is None:
        raise err("U", "input constraints need the gain: give 'B' and 'K' as well")


def _check_roa(values: dict[str, Any], err: Callable[[str, str], FileFormatError]) -> None:
    has_omega = values.get("Omega") is not None
    has_xu = values.get("X") is not None or values.get("U") is not None
    if has_omega and has_xu:
        raise err("Omega", "give either 'Omega' or 'X' and 'U', not both")
    if not has_omega and (values.get("X") is None or values.get("U") is None):
        missing = "X" if values.get("X") is None else "U"
        raise err(missing, "missing: give 'Omega' (in the (u, x) space, u first) or both "
                           "'X' and 'U'")


def _check_mria(values: dict[str, Any], err: Callable[[str, str], FileFormatError]) -> None:
    if (values.get("F") is None) != (values.get("G") is None):
        name = "F" if values.get("F") is None else "G"
        raise err(name, "'F' and 'G' go together (w = F w_prev + G v); give both or neither")
    if values.get("F") is None and values["V"].dim != values["W"].dim:
        raise err("V", f"set has dimension {values['V'].dim} but W has dimension "
                       f"{values['W'].dim}; without F and G, w = w_prev + v")


#: every problem kind the command line knows, by name
PROBLEM_KINDS: dict[str, ProblemKind] = {
    "mrpi": ProblemKind(
        "mrpi",
        "outer epsilon-approximation of the minimal robust positively invariant set of "
        "x+ = A x + w, w in W",
        "robustsets.mrpi(A, W, epsilon=epsilon, **options)",
        (
            FieldSpec("A", "matrix", ("n", "n"), doc="Schur-stable state matrix"),
            FieldSpec("W", "set", ("n",), zonotope=True,
                      doc="disturbance set (bounded, contains 0)"),
            FieldSpec("epsilon", "float", required=False, positive=True, default=1e-4,
                      doc="approximation accuracy (infinity-norm ball radius)"),
        ),
    ),
    "maxrpi": ProblemKind(
        "maxrpi",
        "maximal (robust) positively invariant subset of X for x+ = (A + B K) x (+ w)",
        "robustsets.max_rpi(A + B K, X ∩ {x : K x in U}, W, **options)",
        (
            FieldSpec("A", "matrix", ("n", "n"), doc="state matrix (closed loop if no B, K)"),
            FieldSpec("B", "matrix", ("n", "m"), required=False,
                      doc="input matrix; with K the loop is A + B K"),
            FieldSpec("K", "matrix", ("m", "n"), required=False, doc="gain, u = K x"),
            FieldSpec("X", "set", ("n",), doc="state constraint set"),
            FieldSpec("U", "set", ("m",), required=False,
                      doc="input constraint set (needs B and K)"),
            FieldSpec("W", "set", ("n",), required=False, zonotope=True,
                      doc="additive disturbance set; omit for the nominal system"),
        ),
        _check_maxrpi,
    ),
    "mria": ProblemKind(
        "mria",
        "approximation of the minimal robust invariant attractor (MRIA, chapter 5) in the "
        "lifted space "
        "z = (x, w_prev) of x+ = A_L x + BM w_prev + C w, w = F w_prev + G v",
        "robustsets.mria(A_L, C, W, V, F=F, G=G, BM=BM, tol=tol, **options)",
        (
            FieldSpec("A_L", "matrix", ("n", "n"), doc="closed-loop matrix A + B L"),
            FieldSpec("C", "matrix", ("n", "p"), doc="disturbance input matrix"),
            FieldSpec("W", "set", ("p",), doc="disturbance set (w and w_prev lie in W)"),
            FieldSpec("V", "set", ("q",), doc="set of the innovation v"),
            FieldSpec("F", "matrix", ("p", "p"), required=False,
                      doc="w = F w_prev + G v; omit F and G for F = G = I (rate bound V)"),
            FieldSpec("G", "matrix", ("p", "q"), required=False, doc="see F"),
            FieldSpec("BM", "matrix", ("n", "p"), required=False,
                      doc="feed-forward of w_prev (B M in u = L x + M w_prev); default 0"),
            FieldSpec("tol", "float", required=False, positive=True, default=1e-6,
                      doc="stop when the Hausdorff change of an iterate is below tol"),
        ),
        _check_mria,
    ),
    "roa": ProblemKind(
        "roa",
        "region of attraction of the optimization-free robust controller (chapter 4, "
        "Thm 4.2.2)",
        "controllers.OptimizationFreeController(A, B, K, W, Omega, N, terminal_set)"
        ".region_of_attraction()",
        (
            FieldSpec("A", "matrix", ("n", "n"), doc="state matrix"),
            FieldSpec("B", "matrix", ("n", "m"), doc="input matrix"),
            FieldSpec("K", "matrix", ("m", "n"), doc="stabilising gain, u = K x"),
            FieldSpec("W", "set", ("n",), doc="additive disturbance set"),
            FieldSpec("N", "int", positive=True, doc="horizon"),
            FieldSpec("Omega", "set", ("m+n",), required=False,
                      doc="constraint set of (u, x), u first, as in (4.2)"),
            FieldSpec("X", "set", ("n",), required=False,
                      doc="state constraints (with U instead of Omega: Omega = U x X)"),
            FieldSpec("U", "set", ("m",), required=False, doc="input constraints"),
            FieldSpec("terminal_set", "set", ("n",), required=False,
                      doc="terminal set; default the controller's own choice"),
        ),
        _check_roa,
    ),
    # "verify": Monte-Carlo verification (controllers.verification, issue 10); the
    # options object may hold "generator" (bangbang, uniform, filtered, sinusoid) and
    # the keywords max_failures, backend, scheduler of verify().
    "verify": ProblemKind(
        "verify",
        "Monte-Carlo verification of the optimization-free robust controller (chapter 4): "
        "closed loops under sampled disturbances, violations and time to the target set",
        "controllers.verification.verify(OptimizationFreeController(A, B, K, W, Omega, N), "
        "(A, B, E), generator(Wd), trials, steps, x0=x0, seed=seed, **options)",
        (
            FieldSpec("A", "matrix", ("n", "n"), doc="state matrix"),
            FieldSpec("B", "matrix", ("n", "m"), doc="input matrix"),
            FieldSpec("K", "matrix", ("m", "n"), doc="stabilising gain, u = K x"),
            FieldSpec("W", "set", ("n",), doc="disturbance set in the state space (E Wd)"),
            FieldSpec("Omega", "set", ("m+n",), doc="constraint set of (u, x), u first"),
            FieldSpec("N", "int", positive=True, doc="horizon"),
            FieldSpec("x0", "matrix", ("t", "n"), doc="initial state(s), one per row "
                                                      "(one row: common to all trials)"),
            FieldSpec("E", "matrix", ("n", "p"), required=False,
                      doc="disturbance input matrix (default identity)"),
            FieldSpec("Wd", "set", ("p",), required=False,
                      doc="set the generator samples w from (default W; needed with E)"),
            FieldSpec("trials", "int", positive=True, doc="number of closed loops"),
            FieldSpec("steps", "int", positive=True, doc="steps per closed loop"),
            FieldSpec("seed", "int", required=False, default=0, doc="master seed"),
            FieldSpec("batch_size", "int", required=False, positive=True, default=10000,
                      doc="trials per vectorised batch"),
        ),
    ),
    "nstep": ProblemKind(
        "nstep",
        "N-step (robust) controllable set K_N of x+ = A x + B u (+ w) into the target, "
        "x in X, u in U (explicit Polytope, or implicit ProjectedPolytope with the option "
        "representation = \"implicit\")",
        "robustsets.n_step_controllable_set(A, B, X, U, target, N, W, **options)",
        (
            FieldSpec("A", "matrix", ("n", "n"), doc="state matrix"),
            FieldSpec("B", "matrix", ("n", "m"), doc="input matrix"),
            FieldSpec("X", "set", ("n",), doc="state constraint set"),
            FieldSpec("U", "set", ("m",), doc="input constraint set"),
            FieldSpec("target", "set", ("n",), doc="target set the states are steered into"),
            FieldSpec("N", "int", positive=True, doc="number of steps"),
            FieldSpec("W", "set", ("n",), required=False, zonotope=True,
                      doc="additive disturbance set; omit for the nominal system"),
        ),
    ),
    "template": ProblemKind(
        "template",
        "robust positively invariant polytope {x : T x <= c} of fixed complexity for "
        "x+ = A x + w, w in W, by one linear program (Trodden 2016)",
        "robustsets.rpi_template(A, W, template=template, **options)",
        (
            FieldSpec("A", "matrix", ("n", "n"), doc="Schur-stable state matrix"),
            FieldSpec("W", "set", ("n",), zonotope=True,
                      doc="bounded disturbance set (support function only)"),
            FieldSpec("template", "matrix", ("r", "n"), required=False,
                      doc="template directions T, one per row; default the modal "
                          "template of A (A diagonalisable)"),
        ),
    ),
}


def schema_markdown(kinds: Mapping[str, ProblemKind] | None = None) -> str:
    """The field tables of the problem kinds, as Markdown (used by the documentation).

    Parameters
    ----------
    kinds
        The kinds to describe; default :data:`PROBLEM_KINDS`.

    Returns
    -------
    str
        One section with a field table per kind.
    """
    kinds = PROBLEM_KINDS if kinds is None else kinds
    out: list[str] = []
    for k in kinds.values():
        out.append(f"### `{k.name}`\n")
        out.append(f"{k.summary[0].upper()}{k.summary[1:]}.  Library call: `{k.call}`.\n")
        out.append("| field | kind | shape / dimension | required | meaning |")
        out.append("|---|---|---|---|---|")
        for f in k.fields:
            if f.kind == "matrix":
                shape = f"{f.shape[0]} x {f.shape[1]}"
            elif f.kind == "set":
                shape = f"set in R^{f.shape[0]}" if "+" not in f.shape[0] else \
                    f"set in R^({f.shape[0]})"
                if f.zonotope:
                    shape += " (Polytope or Zonotope)"
            else:
                shape = "number" if f.kind == "float" else "integer"
            req = "yes" if f.required else (f"no (default {f.default:g})"
                                            if isinstance(f.default, (int, float)) else "no")
            out.append(f"| `{f.name}` | {f.kind} | {shape} | {req} | {f.doc} |")
        out.append("")
    return "\n".join(out)
