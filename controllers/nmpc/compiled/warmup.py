"""Cold compile on two cores: the engine's kernels shared between a child process and
this one, the model's here.

numba compiles a ``cache=True`` kernel at its first call and writes it to its disk cache;
later processes load it (milliseconds).  On a machine that never ran the engine, the first
solve of a pendulum MPC compiles two independent groups, one after the other, on one core:

* the *engine* kernels (every ``*_kernels`` module of this package but the source
  generator ``model_kernels``: ``recursion_kernels``, ``qp_kernels``, ``ne_kernels``,
  ``kkt_kernels``, ``gradient_kernels``) -- they take float64/bool/int C-contiguous
  arrays of any shape, so one compiled signature serves every model;
* the *model* kernels (:class:`~controllers.nmpc.compiled.model_backend.ModelKernels`),
  generated per model.

:func:`warm_up` compiles them on two cores.  The engine kernels' signatures are a
recorded table (:data:`~.engine_signatures.SIGNATURES`, heaviest first), so they compile
without a solve: a child interpreter (a fresh ``python`` process, never a fork of the
caller, importing only numba and the kernel modules) compiles rows of the table and
writes numba's disk cache, while the caller builds the model kernels of the problems it
names, linearises each once, and then compiles rows too.  Each takes the heaviest row
nobody has claimed yet (a claim is an exclusive file in a directory of this warm-up), so
no kernel compiles twice and the two finish together, whatever the models cost.  The
linearisation compiles ``gradient_kernels`` here: ``linearize`` calls it only for a
model with compiled kernels.  When both are done the caller's first solve loads the
child's kernels from the disk cache.  The back-propagated stage kernels
(:mod:`.back_propagation_kernels`) are compiled in the caller after its model builds, and
only for problems that can need them (:func:`can_back_propagate`); so is the backward
kernel's signature with the null-space stage, which only problems with more than one
input and mixed rows call (:func:`has_null_space_stages`; the table's signature, without
that stage, compiles in 5 instead of 13 CPU s).

Nothing starts it implicitly: a solve never spawns a process.  The explicit call, the
bench's warm-up (bench/_nmpc_warm.py) and the test session's warm-up (tests/conftest.py)
use it.  A marker file in :func:`~controllers.nmpc.compiled.cache_dir`, named by a hash of
the engine kernel sources, the signature table, the numba version and ``NUMBA_CACHE_DIR``,
says that the warm-up ran to the end on this machine; ``engine="auto"`` then skips the
child (deleting the cache directory or numba's cache is safe: the kernels are compiled
again on demand; with the marker left behind, at the first solve, in the caller's
process).

Cost: the child's wall time (interpreter start, imports of numba and the kernel modules,
its share of the table) runs beside the model builds; :func:`warm_up` returns after both.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import pkgutil
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import cache_dir, enabled, numba

__all__ = ["WarmUpReport", "EngineWarmUp", "warm_up", "engine_kernel_modules", "can_back_propagate",
           "has_null_space_stages"]

#: the values of :func:`warm_up`'s ``engine`` argument
ENGINE_MODES = ("auto", "always", "never")
_RESULT = "RS_WARMUP_RESULT "
_CLAIMS_ENV = "_RS_WARMUP_CLAIMS"  # the claim directory, passed to the child


def _invalid(message: str) -> Exception:
    """An InvalidInputError (imported here: the child, which imports this module, does
    not import robustsets and the SciPy it pulls in)."""
    from robustsets.errors import InvalidInputError

    return InvalidInputError(message)


@dataclass(frozen=True)
class WarmUpReport:
    """What :func:`warm_up` did and how long each part took.

    Attributes
    ----------
    engine
        ``"child"`` (a child process compiled or loaded the engine kernels), ``"cached"``
        (the marker said they were compiled before; no child), ``"skipped"``
        (``engine="never"``), ``"off"`` (compiled path off: numba missing or
        ``ROBUSTSETS_JIT=0``), or ``"failed"`` (the child failed; see ``error``).
    engine_seconds, engine_cpu_seconds
        Wall time of the child from its start to its result, and its CPU time (0 without
        a child).
    compiled, loaded
        Engine kernels (``module.function``) the child compiled, and those it loaded from
        numba's disk cache.
    unused
        Engine kernels with no signature in the child and not in ``here``: the helpers
        compiled into the table's kernels (on an empty cache numba compiles them inside
        their callers, and when those load from the cache not at all) and kernels no row
        of the table names (compiled at their first call in the caller, if it needs
        them).
    here
        Engine kernels compiled (or loaded) in the caller: its share of the table (the
        rows it claimed after its model builds), the child's rows loaded from the disk
        cache once the child is done (every row in the ``"cached"`` mode), the
        back-propagated stage kernels when a problem can need them
        (:func:`can_back_propagate`) and the backward kernel's signature with the
        null-space stage when a problem can need that (:func:`has_null_space_stages`).
    engine_import_seconds, engine_problem_seconds
        Of ``engine_seconds``: the child's interpreter start and imports, and building a
        problem (0: the child compiles from the signature table, without a problem; the
        rest is its share of the table, i.e. the engine kernels' compile or load).
    model_seconds
        Seconds to build (compile or load) the model kernels of each problem, in order.
    seconds
        Wall time of the whole call.
    error
        The child's error message when ``engine == "failed"``, else ``""``.
    table_errors
        One message per row of the signature table that failed to compile, in either
        process (the table is out of date with a kernel; that kernel compiles at its
        first call instead).
    """

    engine: str
    engine_seconds: float = 0.0
    engine_cpu_seconds: float = 0.0
    compiled: tuple[str, ...] = ()
    loaded: tuple[str, ...] = ()
    unused: tuple[str, ...] = ()
    here: tuple[str, ...] = ()
    engine_import_seconds: float = 0.0
    engine_problem_seconds: float = 0.0
    model_seconds: tuple[float, ...] = field(default_factory=tuple)
    seconds: float = 0.0
    error: str = ""
    table_errors: tuple[str, ...] = ()


def engine_kernel_modules() -> list[str]:
    """Names of the engine kernel modules: every ``*_kernels`` module of this package but
    the model's source generator ``model_kernels``.

    Returns
    -------
    list of str
        Fully qualified module names, sorted (found on disk, not imported).

    Notes
    -----
    Found by name, so a kernel module added or split later is included without a list to
    keep up to date.  Cost: one directory listing.
    """
    here = Path(__file__).resolve().parent
    return sorted(f"{__package__}.{m.name}" for m in pkgutil.iter_modules([str(here)])
                  if m.name.endswith("_kernels") and m.name != "model_kernels")


def _dispatchers() -> list[tuple[str, Any]]:
    """``(module.function, dispatcher)`` of every numba dispatcher the engine kernel
    modules define (imports them, and so numba)."""
    is_jitted = numba().extending.is_jitted
    out = []
    for name in engine_kernel_modules():
        mod = importlib.import_module(name)
        short = name.rsplit(".", 1)[1]
        for attr, obj in sorted(vars(mod).items()):
            if is_jitted(obj) and getattr(obj, "__module__", None) == name:
                out.append((f"{short}.{attr}", obj))
    return out


def _marker() -> Path:
    """Marker of a completed engine warm-up, named by what decides numba's cache entries."""
    key = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in [*engine_kernel_modules(), f"{__package__}.engine_signatures"]:
        key.update(name.encode())
        key.update((here / f"{name.rsplit('.', 1)[1]}.py").read_bytes())
    nb = numba()
    key.update(str(getattr(nb, "__version__", "")).encode())
    key.update(os.environ.get("NUMBA_CACHE_DIR", "").encode())
    key.update(sys.version.encode())
    return cache_dir() / f"_rs_engine_{key.hexdigest()[:20]}"


def _claimer(directory: str) -> Any:
    """``claim(i)``: True when this process created the claim file of table row ``i`` in
    ``directory`` (atomic: exactly one process gets each row)."""

    def claim(i: int) -> bool:
        try:
            os.close(os.open(os.path.join(directory, str(i)),
                             os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
        return True

    return claim


def _child_main() -> None:  # pragma: no cover - runs in the child interpreter
    """The child: compile the rows of the signature table it claims in the directory named
    by ``$_RS_WARMUP_CLAIMS`` (heaviest first); print a JSON result line (see
    :data:`_RESULT`)."""
    entered, t0 = time.time(), time.perf_counter()  # the kernel modules' package is imported
    try:
        from .engine_signatures import SIGNATURES, compile_entries

        claims = os.environ.get(_CLAIMS_ENV)
        compiled, loaded, failed = compile_entries(
            SIGNATURES, _claimer(claims) if claims else None)
        unused = [name for name, disp in _dispatchers() if not disp.signatures]
        out: dict[str, Any] = {"compiled": sorted(set(compiled)),
                               "loaded": sorted(set(loaded)), "unused": unused,
                               "failed": failed, "problem_seconds": 0.0}
    except BaseException as exc:
        out = {"error": f"{type(exc).__name__}: {exc}"}
    # wall clock (time.time) at entry and exit, compared with the parent's at the start;
    # process_time counts the interpreter start and the imports too
    out.update(entered=entered, ended=time.time(), solve_seconds=time.perf_counter() - t0,
               cpu_seconds=time.process_time())
    sys.stdout.write(_RESULT + json.dumps(out) + "\n")
    sys.stdout.flush()


# The child's program.  It imports the kernel modules without running
# controllers/nmpc/__init__.py (which imports the solvers, sympy and, through robustsets,
# SciPy: about 1-2 s of the child's critical path): a bare package object stands in for
# ``controllers.nmpc``, so that ``controllers.nmpc.compiled`` and its kernel modules load
# from their files under their own names (the names and files numba's disk cache keys on).
_CHILD_CODE = """
import os, sys, types
import controllers
_pkg = types.ModuleType("controllers.nmpc")
_pkg.__path__ = [os.path.join(os.path.dirname(controllers.__file__), "nmpc")]
sys.modules["controllers.nmpc"] = _pkg
from {module} import _child_main
_child_main()
"""


def _start_child(claims: str | None = None) -> subprocess.Popen[str]:
    """A fresh interpreter running :func:`_child_main`, with this package importable and
    ``claims`` (the claim directory, or None: compile every row) in its environment."""
    root = str(Path(__file__).resolve().parents[3])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    env.pop(_CLAIMS_ENV, None)
    if claims is not None:
        env[_CLAIMS_ENV] = claims
    code = _CHILD_CODE.format(module=__name__)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _child_result(proc: subprocess.Popen[str], timeout: float) -> dict[str, Any]:
    """The child's result line, or ``{"error": ...}``."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"error": f"the engine warm-up child did not finish in {timeout:g} s"}
    for line in reversed(out.splitlines()):
        if line.startswith(_RESULT):
            return dict(json.loads(line[len(_RESULT):]))
    tail = " | ".join(err.strip().splitlines()[-3:])
    return {"error": f"the engine warm-up child exited with code {proc.returncode}: {tail}"}


def _build_model(p: Any) -> float:
    """Build ``p``'s model kernels and linearise once at zeros (the compiled gradient
    assembly of ``linearize`` runs only with model kernels, so the child cannot reach it);
    returns the seconds."""
    import numpy as np

    t = time.perf_counter()
    kernels = getattr(p.model, "kernels", None)  # a CallableModel has none
    if kernels is not None and kernels.build() is not None:
        N, nx = p.N, p.nx
        with np.errstate(all="ignore"):
            p.linearize(np.zeros((N + 1, nx)), np.zeros((N, p.nu)), np.zeros((N + 1, nx)),
                        np.zeros((N, p.nc)), np.zeros((N + 1, p.ncs)), second_order=False)
    return time.perf_counter() - t


def _check_timeout(timeout: Any, where: str) -> None:
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (
            math.isfinite(timeout) and timeout > 0):
        raise _invalid(f"{where}: timeout must be a positive number, got {timeout!r}")


def _load_table() -> tuple[str, ...]:
    """Every row of the engine signature table compiled or loaded in this process (from
    numba's disk cache: 20-60 ms per kernel in a fresh process, nothing for a row already
    here), so that no first call of an engine kernel -- e.g. the first QP of an MPC loop
    -- loads one inside a timed step; the kernels' names, sorted.  A row that fails is
    left to its first call (the child's or the caller's share already reported it)."""
    from .engine_signatures import SIGNATURES, compile_entries

    compiled, loaded, _ = compile_entries(SIGNATURES)
    return tuple(sorted(set(compiled + loaded)))


def can_back_propagate(problem: Any) -> bool:
    """True when a working set of ``problem`` can hold more rows at one stage than it has
    inputs, so that its recursion meets back-propagated stages (Remark 2.1.7): state rows
    (``ncs > 0``), or more mixed rows than the two bounds of each input (``nc > 2 nu``).

    Parameters
    ----------
    problem
        An :class:`~controllers.nmpc.OptimalControlProblem`.

    Returns
    -------
    bool
        The test above; O(1).
    """
    return bool(problem.ncs > 0 or problem.nc > 2 * problem.nu)


def has_null_space_stages(problem: Any) -> bool:
    """True when a stage of ``problem`` can hold fewer working mixed rows than inputs but
    some (``nu > 1`` and ``nc > 0``): its backward runs call the kernel signature with the
    null-space stage (:func:`~.recursion_kernels.null_space_argument`).

    Parameters
    ----------
    problem
        An :class:`~controllers.nmpc.OptimalControlProblem`.

    Returns
    -------
    bool
        The kernel's own rule, applied to the problem's dimensions (imports the kernels,
        hence numba); O(1).
    """
    from .recursion_kernels import null_space_argument

    return null_space_argument(problem.nu, problem.nc) is not None


def _warm_null_space(problems: tuple[Any, ...]) -> tuple[str, ...]:
    """Compile (or load) the backward kernel's signature with the null-space stage here
    when one of ``problems`` can need it (:func:`has_null_space_stages`); the kernel's
    name when it then has that signature, else ().

    The signature table holds the kernel without that stage (``null_space`` None: the
    warm-up's single-input problem), which compiles in 5 instead of 13 CPU s; the other
    signature is the table's with ``null_space`` boolean, compiled in the caller after its
    model builds, as the back-propagated stage kernels are, and only for the problems
    that call it."""
    if not any(has_null_space_stages(p) for p in problems):
        return ()
    from numba import types
    from numba.core.sigutils import normalize_signature

    from .engine_signatures import SIGNATURES, compile_entries, signature_text

    name = "recursion_kernels.backward"
    rows = [sig for n, sig, _ in SIGNATURES if n == name]
    if not rows:  # (a table without the kernel: it compiles at its first call)
        return ()
    args = list(normalize_signature(rows[0])[0])
    if not args or args[-1] != types.none:
        return ()
    args[-1] = types.boolean
    compiled, loaded, _ = compile_entries([(name, signature_text(args), 0.0)])
    return tuple(compiled + loaded)


def _warm_back_propagation(problems: tuple[Any, ...]) -> tuple[str, ...]:
    """Compile (or load) the back-propagated stage kernels here when one of ``problems``
    can need them; the names of the kernels that then have a signature in this process.

    They are compiled in the caller, after its model builds, not in the child: the child's
    engine compile is the longer path, and a problem without such stages (the pendulum
    with input bounds) never calls them."""
    if not any(can_back_propagate(p) for p in problems):
        return ()
    from .back_propagation import warm_back_propagation

    warm_back_propagation()
    return tuple(name for name, disp in _dispatchers()
                 if name.startswith("back_propagation_kernels.") and disp.signatures)


class EngineWarmUp:
    """An engine warm-up in progress: the child started by :meth:`start`, waited for by
    :meth:`finish` (which first builds the models' kernels here, then compiles the rows
    of the engine signature table the child has not reached).

    Use it to start the child *before* the problems exist, so that their tracing and
    code generation (seconds for a pendulum) also run beside the engine compile::

        job = EngineWarmUp.start()
        ocp = OptimalControlProblem.from_continuous(...)
        report = job.finish(ocp)

    :func:`warm_up` is ``EngineWarmUp.start(engine).finish(*problems)``.

    Parameters
    ----------
    mode
        What :meth:`start` decided (``"child"``, ``"cached"``, ``"skipped"``, ``"off"``).
    proc
        The child process, or None.
    t0
        ``time.perf_counter()`` at the start.
    claims
        The directory where the child and :meth:`finish` claim rows of the signature
        table (removed by :meth:`finish`), or None: the child compiles every row.
    """

    def __init__(self, mode: str, proc: subprocess.Popen[str] | None, t0: float,
                 claims: str | None = None) -> None:
        self.mode = mode
        self.proc = proc
        self.t0 = t0
        self.claims = claims
        self.started = time.time()  # wall clock, compared with the child's
        self._marker = _marker() if mode == "child" else None

    @classmethod
    def start(cls, engine: str = "auto") -> EngineWarmUp:
        """Start the child that compiles the engine kernels, if it is needed.

        Parameters
        ----------
        engine
            ``"auto"``: start the child unless the marker of a completed warm-up is in
            :func:`~controllers.nmpc.compiled.cache_dir`; ``"always"``: start it anyway
            (it then only loads what is cached); ``"never"``: no child.

        Returns
        -------
        EngineWarmUp
            The job; call :meth:`finish`.  Cost: one process start (returns at once).

        Raises
        ------
        InvalidInputError
            When ``engine`` is not one of :data:`ENGINE_MODES`.
        """
        t0 = time.perf_counter()
        if engine not in ENGINE_MODES:
            raise _invalid(f"warm_up: engine must be one of {ENGINE_MODES}, got {engine!r}")
        if not enabled():
            return cls("off", None, t0)
        if engine == "never":
            return cls("skipped", None, t0)
        if engine == "auto" and _marker().exists():
            return cls("cached", None, t0)
        wall0 = time.time()  # wall clock, compared with the child's
        claims = tempfile.mkdtemp(prefix="rs-warmup-claims-")
        try:
            proc = _start_child(claims)
        except BaseException:
            shutil.rmtree(claims, ignore_errors=True)
            raise
        job = cls("child", proc, t0, claims)
        job.started = wall0
        return job

    def finish(self, *problems: Any, timeout: float = 900.0) -> WarmUpReport:
        """Build the model kernels of ``problems`` here, then wait for the child.

        Parameters
        ----------
        *problems
            :class:`~controllers.nmpc.OptimalControlProblem` instances whose model
            kernels are built in this process (each is also linearised once at zeros,
            which compiles the gradient kernel of ``linearize``).
        timeout
            Seconds to wait for the child after the model builds; a child still running
            then is killed and the report says ``"failed"``.

        Returns
        -------
        WarmUpReport
            What ran and how long each part took.

        Raises
        ------
        InvalidInputError
            When a problem is not an OptimalControlProblem or ``timeout`` is not a
            positive number (the child is stopped first).

        Warns
        -----
        RuntimeWarning
            When the child fails: the engine kernels then compile at the first solve, in
            this process, as without the warm-up.
        """
        from ..problem import OptimalControlProblem

        try:
            for i, p in enumerate(problems):
                if not isinstance(p, OptimalControlProblem):
                    raise _invalid(
                        f"warm_up: problems[{i}] must be an OptimalControlProblem, got "
                        f"{type(p).__name__}")
            _check_timeout(timeout, "warm_up")
        except Exception:
            self._stop()
            raise
        if self.mode == "off":
            return WarmUpReport("off", model_seconds=tuple(0.0 for _ in problems),
                                seconds=time.perf_counter() - self.t0)
        try:
            model_seconds = tuple(_build_model(p) for p in problems)
            share, failed_here = self._compile_share()
            parent = tuple(sorted(set(share)))
            for extra in (_warm_back_propagation(problems), _warm_null_space(problems)):
                parent += tuple(n for n in extra if n not in parent)
        except BaseException:
            self._stop()
            raise
        if self.proc is None:
            here = _load_table() if self.mode == "cached" else ()
            return WarmUpReport(self.mode, model_seconds=model_seconds, here=here,
                                seconds=time.perf_counter() - self.t0)
        got = _child_result(self.proc, timeout)
        self.proc = None
        self._drop_claims()
        if "error" not in got:  # the child's rows, from the disk cache into this process
            parent += tuple(n for n in _load_table() if n not in parent)
        ended = float(got.get("ended", time.time()))
        common: dict[str, Any] = {"engine_seconds": max(0.0, ended - self.started),
                                  "engine_cpu_seconds": float(got.get("cpu_seconds", 0.0)),
                                  "model_seconds": model_seconds,
                                  "seconds": time.perf_counter() - self.t0}
        if "error" in got:
            warnings.warn(f"warm_up: {got['error']}; the engine kernels compile at the "
                          "first solve instead", RuntimeWarning, stacklevel=2)
            return WarmUpReport("failed", error=str(got["error"]), **common)
        if self._marker is not None:
            try:
                self._marker.touch()
            except OSError:
                pass
        unused = tuple(n for n in got["unused"] if n not in parent)
        errors = tuple(got.get("failed", ())) + tuple(failed_here)
        if errors:
            warnings.warn(f"warm_up: {len(errors)} rows of the engine signature table did "
                          f"not compile (first: {errors[0]}); those kernels compile at "
                          "their first call instead", RuntimeWarning, stacklevel=2)
        return WarmUpReport("child", compiled=tuple(got["compiled"]),
                            loaded=tuple(got["loaded"]), unused=unused, here=parent,
                            engine_import_seconds=max(0.0, float(got["entered"]) - self.started),
                            engine_problem_seconds=float(got["problem_seconds"]),
                            table_errors=errors, **common)

    def _compile_share(self) -> tuple[list[str], list[str]]:
        """Compile the rows of the signature table the child has not claimed, each time
        the heaviest one left; the kernels compiled or loaded here and the messages of
        rows that failed."""
        if self.claims is None or self.proc is None:
            return [], []
        from .engine_signatures import SIGNATURES, compile_entries

        compiled, loaded, failed = compile_entries(SIGNATURES, _claimer(self.claims))
        return compiled + loaded, failed

    def _drop_claims(self) -> None:
        if self.claims is not None:
            shutil.rmtree(self.claims, ignore_errors=True)
            self.claims = None

    def _stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.communicate()
            self.proc = None
        self._drop_claims()


def warm_up(*problems: Any, engine: str = "auto", timeout: float = 900.0) -> WarmUpReport:
    """Compile the engine's kernels in a child process while this one builds the models'.

    After the call, a solve of any of ``problems`` compiles nothing: its model kernels
    are built here, the engine kernels of the signature table are in numba's disk cache
    (written by the child) and loaded into this process (also when an earlier warm-up
    compiled them: ``"cached"``), so that no kernel loads inside a timed step -- the
    first QP step of an MPC loop would otherwise pay 20-60 ms per kernel.  With the
    compiled path off it does nothing.  The same as
    ``EngineWarmUp.start(engine).finish(*problems, timeout=timeout)``; start the
    :class:`EngineWarmUp` before building the problems to overlap their tracing too.

    Parameters
    ----------
    *problems
        :class:`~controllers.nmpc.OptimalControlProblem` instances whose model kernels
        are built in this process (none: only the engine kernels).  A problem with
        callable derivatives (no generated model) has nothing to build.
    engine
        ``"auto"``: start the child unless the marker of a completed warm-up is in
        :func:`~controllers.nmpc.compiled.cache_dir`; ``"always"``: start it anyway
        (it then only loads what is cached); ``"never"``: no child.
    timeout
        Seconds to wait for the child after the model builds; a child still running
        then is killed and the report says ``"failed"``.

    Returns
    -------
    WarmUpReport
        What ran and how long each part took.

    Raises
    ------
    InvalidInputError
        When a problem is not an OptimalControlProblem, ``engine`` is not one of
        :data:`ENGINE_MODES`, or ``timeout`` is not a positive number.

    Warns
    -----
    RuntimeWarning
        When the child fails: the engine kernels then compile at the first solve, in
        this process, as without the warm-up.

    Notes
    -----
    Wall time: about max(engine compile, sum of model builds) plus the child's
    interpreter start (~1-2 s) on two free cores; on one core about their sum.  The child
    inherits the environment, so numba's cache location (``NUMBA_CACHE_DIR``) and
    ``ROBUSTSETS_CACHE_DIR`` are the caller's.
    """
    _check_timeout(timeout, "warm_up")
    if engine not in ENGINE_MODES:  # before any problem check starts a child
        raise _invalid(f"warm_up: engine must be one of {ENGINE_MODES}, got {engine!r}")
    from ..problem import OptimalControlProblem

    for i, p in enumerate(problems):
        if not isinstance(p, OptimalControlProblem):
            raise _invalid(
                f"warm_up: problems[{i}] must be an OptimalControlProblem, got "
                f"{type(p).__name__}")
    return EngineWarmUp.start(engine).finish(*problems, timeout=timeout)
