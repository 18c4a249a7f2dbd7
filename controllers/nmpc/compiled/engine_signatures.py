"""The engine kernels' compiled signatures: what the warm-up compiles, and in which order.

The engine kernels (:func:`~controllers.nmpc.compiled.warmup.engine_kernel_modules`) are
called from Python with C-contiguous writable float64/bool/int arrays and Python scalars,
so each is compiled for one numba signature whatever the model, horizon or active set.
:data:`SIGNATURES` lists them: the kernels a solve calls from Python (its *roots*; the
helpers they call compile inside them), each with its signature in numba's string syntax
and the CPU seconds its cold compile took (callees included) when the table was recorded.
The rows are sorted by that cost, heaviest first: the warm-up's child and its caller (once
its models are built) each take the heaviest row nobody has taken yet
(:func:`compile_entries` with a claim), so the two finish within about the cost of the
lightest rows of each other (longest-processing-time-first scheduling).

The table is recorded, not written by hand::

    python -m controllers.nmpc.compiled.engine_signatures

compiles the solves of the warm-up's small problem (an ActiveSetSQP solve, an InPA-SQP
solve and three steps) in a fresh interpreter with an empty numba cache and prints the
table's source; ``tests/nmpc/test_engine_signatures.py`` fails when a kernel's arguments
change without the table (the solves then call a root or a signature it does not list).

Cost: :func:`compile_entries` one numba compile (seconds) or disk-cache load
(milliseconds) per row; :func:`record` a cold compile of every engine kernel.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["SIGNATURES", "signature_text", "compile_entries", "record",
           "table_source"]

#: ``(module.function, signature, seconds)``: a root kernel, its argument types in numba's
#: signature syntax, and its measured cold-compile CPU seconds (callees included)
Entry = tuple[str, str, float]

_PACKAGE = "controllers.nmpc.compiled"  # (not from __name__: "__main__" as a command)

# recorded by ``python -m controllers.nmpc.compiled.engine_signatures`` (see the module
# docstring); do not edit by hand
SIGNATURES: tuple[Entry, ...] = (
    ('recursion_kernels.backward',
     "(int64, float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], "
     "float64[:, :, ::1], float64[:, :, ::1], float64[::1], boolean[::1], int8[::1], "
     "boolean[:, ::1], boolean[:, ::1], float64[:, :, ::1], float64[:, :, ::1], "
     "int64[:, ::1], float64[:, ::1], boolean, float64, float64, int64[::1], none)",
     7.38),
    ('ne_kernels.ne_correction',
     "(boolean, int64, float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], boolean[:, ::1], "
     "boolean[:, ::1], float64[::1], float64[:, :, ::1], float64[:, :, ::1], "
     "float64[:, :, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], "
     "float64[:, :, ::1], float64[:, ::1], float64[:, :, ::1], float64[:, ::1], "
     "float64[::1], float64, boolean, float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], boolean[:, ::1], "
     "boolean[:, ::1], float64[:, ::1], float64[:, ::1])",
     4.12),
    ('qp_kernels.exchange',
     "(float64[:, ::1], float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], "
     "float64[:, :, ::1], boolean[:, ::1], boolean[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64, float64, "
     "boolean[:, ::1], int64[::1], boolean[:, ::1], boolean[:, ::1])",
     1.71),
    ('kkt_kernels.kkt_reductions',
     "(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "boolean[:, ::1], boolean[:, ::1], float64, float64[::1])",
     1.62),
    ('recursion_kernels.determined',
     "(boolean[:, ::1], float64[:, :, ::1], float64, int8[::1], int64[:, ::1], "
     "float64[:, :, ::1])",
     1.4),
    ('recursion_kernels.prepare',
     "(float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], float64[:, :, ::1], "
     "float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], float64[:, :, ::1], "
     "float64[:, ::1], boolean, float64[:, :, ::1], float64[:, :, ::1], "
     "float64[:, :, ::1], float64[:, :, ::1])",
     1.39),
    ('step_kernels.rollout_merits',
     "(int64, int64, float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1])",
     1.03),
    ('recursion_kernels.forward',
     "(float64[:, :, ::1], float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[::1], int8[::1], float64[:, :, ::1], "
     "int64[:, ::1], boolean, float64[::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1])",
     1.01),
    ('step_kernels.full_step_into',
     "(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], boolean[:, ::1], boolean[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], boolean[:, ::1], boolean[:, ::1])",
     0.83),
    ('step_kernels.full_step_merit',
     "(int64, float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], boolean[:, ::1], boolean[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1], boolean[:, ::1], boolean[:, ::1], float64[::1], float64[::1])",
     0.81),
    ('qp_kernels.multiplier_gradients',
     "(float64[:, ::1], float64[:, ::1], float64[:, :, ::1], float64[:, :, ::1], "
     "float64[:, :, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
     "float64[:, ::1])",
     0.71),
    ('recursion_kernels.setup',
     "(boolean[:, ::1], boolean[:, ::1], float64[:, ::1], float64[:, ::1], boolean, "
     "float64[:, ::1], float64[::1], float64[:, ::1], float64[::1], boolean[::1], "
     "int8[::1])",
     0.4),
    ('step_kernels.abs_maxima',
     "(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1])",
     0.32),
    ('qp_kernels._remember',
     "(boolean[:, ::1], int64, boolean[:, ::1], boolean[:, ::1])",
     0.3),
    ('step_kernels.zero_off_working_set',
     "(float64[:, ::1], boolean[:, ::1])",
     0.18),
)


def signature_text(args: Sequence[Any]) -> str:
    """numba's signature syntax for argument types, e.g. ``(int64, float64[:, ::1])``.

    Parameters
    ----------
    args
        numba types of the arguments.

    Returns
    -------
    str
        The text :func:`numba.core.sigutils.normalize_signature` reads back to ``args``
        (a tuple display: one argument is written ``(int64,)``).

    Raises
    ------
    ValueError
        For a type the engine never passes (an array that is not C-contiguous, writable
        and aligned; anything but arrays, booleans, integers, floats and None): such a
        signature could not be restated in the table.
    """
    from numba import types

    def one(t: Any) -> str:
        if isinstance(t, types.Array):
            if t.layout != "C" or not t.mutable or not t.aligned or t.ndim < 1:
                raise ValueError(f"no table syntax for the array type {t}")
            dims = ", ".join([":"] * (t.ndim - 1) + ["::1"])
            return f"{one(t.dtype)}[{dims}]"
        if t == types.boolean:
            return "boolean"
        if isinstance(t, types.NoneType):  # (an argument whose None prunes a branch)
            return "none"
        if isinstance(t, (types.Integer, types.Float)) and not isinstance(t, types.Literal):
            return str(t)
        raise ValueError(f"no table syntax for the type {t}")

    texts = [one(t) for t in args]
    return "(" + ", ".join(texts) + ("," if len(texts) == 1 else "") + ")"  # a tuple


def _dispatcher(name: str) -> Any:
    module, attr = name.split(".")
    return getattr(importlib.import_module(f"{_PACKAGE}.{module}"), attr)


def compile_entries(entries: Sequence[Entry], claim: Callable[[int], bool] | None = None
                    ) -> tuple[list[str], list[str], list[str]]:
    """Compile (or load from numba's disk cache) the rows of the table, in order.

    Parameters
    ----------
    entries
        Table rows (:data:`SIGNATURES`).
    claim
        ``claim(i)`` is asked before row ``i``: True means "compile it here", False that
        another process has taken it (the row is skipped).  None compiles every row.

    Returns
    -------
    tuple of three lists
        Kernels (``module.function``) compiled here, those loaded from the disk cache,
        and one message per row that failed (a table out of date with a kernel: that
        kernel then compiles at its first call, as without the warm-up).
    """
    from numba.core.sigutils import normalize_signature

    compiled: list[str] = []
    loaded: list[str] = []
    failed: list[str] = []
    for i in range(len(entries)):
        if claim is not None and not claim(i):
            continue
        name, sig, _ = entries[i]
        try:
            disp = _dispatcher(name)
            misses = sum(disp.stats.cache_misses.values())
            # a tuple of types, as a call passes it: numba's disk cache keys an entry on
            # the signature object given to compile (a string would key it apart)
            disp.compile(tuple(normalize_signature(sig)[0]))
        except Exception as exc:  # numba's typing errors have many classes
            failed.append(f"{name}{sig}: {type(exc).__name__}: {str(exc)[:300]}")
            continue
        (compiled if sum(disp.stats.cache_misses.values()) > misses else loaded).append(name)
    return compiled, loaded, failed


def _small_problem() -> tuple[Any, Any]:
    """The built-in problem whose solves call the engine kernels: a damped pendulum with
    input bounds (active at the start), N = 8 (one problem: the kernels have one signature
    each, whatever the shapes and active sets).  No state row: with one, the working rows
    of a stage can outnumber its input and the solves would compile the back-propagated
    stage kernels too, which only such problems need (the warm-up's caller warms them for those,
    :func:`~.warmup.can_back_propagate`)."""
    import numpy as np

    from .. import OptimalControlProblem, ops

    def dyn(x: Any, u: Any) -> Any:
        return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * (-ops.sin(x[0]) - 0.2 * x[1] + u[0])])

    def cost(x: Any, u: Any) -> Any:
        return x[0] * x[0] + 0.1 * x[1] * x[1] + 0.01 * u[0] * u[0]

    def term(x: Any) -> Any:
        return 10.0 * (x[0] * x[0] + x[1] * x[1])

    def bounds(x: Any, u: Any) -> Any:
        return np.array([u[0] - 0.5, -u[0] - 0.5])

    return OptimalControlProblem(2, 1, 8, dyn, cost, term, bounds), np.array([1.0, 0.0])


def _small_problem_solves() -> None:
    """The solves whose engine kernel calls the signature table records
    (:func:`record`): an ActiveSetSQP solve, an InPA-SQP solve and
    three warm steps (the shift and the NE correction) of :func:`_small_problem`, its
    model kept on the NumPy path (so that no model kernel compiles), then the kernels
    that only a generated model's solves call (:data:`_BY_ADDRESS`)."""
    import numpy as np

    from .. import ActiveSetSQP, InPASQP

    ocp, x0 = _small_problem()
    ocp.model.jit_after = sys.maxsize
    ActiveSetSQP(ocp, raise_on_failure=False).solve(x0)
    inpa = InPASQP(ocp, raise_on_failure=False)
    res = inpa.solve(x0)
    for _ in range(3):
        res = inpa.step(res.x[1] + np.array([0.01, -0.01]))
    _model_entry_kernels()


#: the kernels that call a model's compiled code by address (:mod:`.addresses`), with the
#: signature of their calls: a solve calls them only with a generated model, whose compile
#: the recording leaves out, so they are compiled here by signature (the address is an
#: argument: the same signature for every model)
_BY_ADDRESS = (
    ("step_kernels", "full_step_merit",
     "(int64, " + "float64[:, ::1], " * 5 + "boolean[:, ::1], " * 2 + "float64[:, ::1], " * 10
     + "boolean[:, ::1], " * 2 + "float64[::1], float64[::1])"),
    ("step_kernels", "rollout_merits",
     "(int64, int64, float64[::1], " + "float64[:, ::1], " * 6 + "float64[::1])"),
)


def _model_entry_kernels() -> None:
    """Compile the :data:`_BY_ADDRESS` kernels for their signatures (the table then lists
    them as the roots they are in a solve)."""
    from numba.core.sigutils import normalize_signature

    for module, function, sig in _BY_ADDRESS:
        kernel = getattr(importlib.import_module(f"{_PACKAGE}.{module}"), function)
        kernel.compile(tuple(normalize_signature(sig)[0]))


def record() -> list[Entry]:
    """The table's rows from the small problem's solves, run here.

    Returns
    -------
    list of Entry
        Every engine kernel signature the solves called from Python, sorted by cold
        compile CPU seconds (heaviest first; 0 for a signature this process loaded from
        the disk cache, so record with an empty ``NUMBA_CACHE_DIR``, as the command line
        does).

    Notes
    -----
    A root is a compile of an engine kernel that starts while no other compile runs (or a
    disk-cache load, which only a call from Python makes).  Run it in a fresh interpreter:
    signatures compiled before are not seen.  Cost: the solves, i.e. a cold compile of
    the engine kernels (about 20 s of CPU).
    """
    from numba.core import event

    from .warmup import _dispatchers

    names = {id(d): n for n, d in _dispatchers()}
    depth: list[Any] = []
    found: dict[tuple[str, str], float] = {}

    class _Roots(event.Listener):
        def on_start(self, ev: Any) -> None:
            depth.append((ev.data["dispatcher"], ev.data["args"], time.process_time()))

        def on_end(self, ev: Any) -> None:
            disp, args, t0 = depth.pop()
            if not depth and id(disp) in names:
                key = (names[id(disp)], signature_text(args))
                found[key] = found.get(key, 0.0) + time.process_time() - t0

    listener = _Roots()
    event.register("numba:compile", listener)
    try:
        _small_problem_solves()
    finally:
        event.unregister("numba:compile", listener)
    for n, d in _dispatchers():
        for sig in d.stats.cache_hits:
            found.setdefault((n, signature_text(sig)), 0.0)
    rows = [(n, s, round(t, 2)) for (n, s), t in found.items()]
    return sorted(rows, key=lambda r: (-r[2], r[0], r[1]))


def table_source(rows: Sequence[Entry]) -> str:
    """The Python source of :data:`SIGNATURES` for ``rows``.

    Parameters
    ----------
    rows
        Table rows (from :func:`record`).

    Returns
    -------
    str
        ``SIGNATURES: tuple[Entry, ...] = (...)``, one row per line group.
    """
    lines = ["SIGNATURES: tuple[Entry, ...] = ("]
    for name, sig, sec in rows:
        parts, depth, cur = [], 0, ""
        for ch in sig[1:-1]:  # the arguments: split at the commas outside brackets
            depth += (ch == "[") - (ch == "]")
            if ch == "," and depth == 0:
                parts.append(cur.strip())
                cur = ""
            else:
                cur += ch
        if cur.strip():
            parts.append(cur.strip())
        lines.append(f"    ({name!r},")
        line = '     "('
        for j, p in enumerate(parts):
            piece = p + (", " if j < len(parts) - 1 else "")
            if len(line) + len(piece) > 86:
                lines.append(line + '"')
                line = '     "'
            line += piece
        lines.append(line + ("," if len(parts) == 1 else "") + ')",')
        lines.append(f"     {sec!r}),")
    lines.append(")")
    return "\n".join(lines) + "\n"


def _record_cold() -> list[Entry]:
    """:func:`record` in a fresh interpreter with empty numba and model caches."""
    with tempfile.TemporaryDirectory() as nb, tempfile.TemporaryDirectory() as rs:
        root = str(Path(__file__).resolve().parents[3])
        env = {**os.environ, "NUMBA_CACHE_DIR": nb, "ROBUSTSETS_CACHE_DIR": rs,
               "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get(
                   "PYTHONPATH")])])}
        env.pop("ROBUSTSETS_JIT", None)
        code = (f"import json; from {_PACKAGE}.engine_signatures import record; "
                "print('RS_ROWS ' + json.dumps(record()))")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, check=True, timeout=1800).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("RS_ROWS "))
    return [tuple(r) for r in json.loads(line[len("RS_ROWS "):])]  # type: ignore[misc]


if __name__ == "__main__":  # pragma: no cover - the maintenance command
    sys.stdout.write(table_source(_record_cold()))
