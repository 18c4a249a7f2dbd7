"""The compiled backend of the NMPC engine (numba), and the switch that picks it.

Policy
------
numba is a dependency of the package, but the engine never requires it: where it does not
import (a platform without numba wheels) the NumPy reference runs.  The solvers' NumPy code
is the reference implementation and stays the fallback: every compiled kernel computes the
same quantities with the same operation order where that is possible, and the tests compare
the two paths on random and degenerate data.  A compiled kernel is used when

* numba imports, and
* the environment variable ``ROBUSTSETS_JIT`` is not ``0``/``false``/``off``, and
* no :func:`disabled` block is active.

Why: at the horizons of the dissertation's examples (N = 20-140) one SQP iteration is a
few hundred small-array NumPy calls (about 1 us each, whatever the array size), so the
fixed call overhead, not arithmetic, sets the time per MPC step.  Compiled loops over
the stages remove that overhead; nothing else in the stack compiles Python loops.

Compiled functions are cached on disk (numba ``cache=True``), so the JIT cost (seconds)
is paid once per machine and kernel signature.  Generated per-model kernels are written
as source files to :func:`cache_dir` first, because numba caches only functions that
live in a file.

An MPC step asks the switch 4-30 times; :func:`pinned` (a decorator of the solvers'
``solve``/``step``) reads the environment once per call instead: inside a pinned call the
environment variable's value at entry holds, and :func:`disabled` blocks still act.

Costs: :func:`enabled` O(1) (one environment lookup, ~1 us, or none inside a pinned call);
:func:`module_from_source` O(len(source)) plus one import.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from functools import wraps
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

__all__ = ["available", "enabled", "disabled", "pinned", "numba", "cache_dir",
           "module_from_source"]

_ENV = "ROBUSTSETS_JIT"
_CACHE_ENV = "ROBUSTSETS_CACHE_DIR"
_numba: ModuleType | None = None
_probed = False
_off_depth = 0
_pinned: bool | None = None  # the environment's verdict inside a pinned call


def available() -> bool:
    """True when numba can be imported (probed once, lazily: importing numba costs ~0.3 s).

    Returns
    -------
    bool
        Whether the compiled backend can run on this machine.
    """
    global _numba, _probed
    if not _probed:
        _probed = True
        nb: Any
        try:
            import numba as nb
        except Exception:  # ImportError, or a numba/NumPy version mismatch at import
            nb = None
        _numba = nb
    return _numba is not None


_OFF_VALUES = frozenset({"0", "false", "off", "no"})


def _env_value() -> str | None:
    return os.environ.get(_ENV)


def enabled() -> bool:
    """True when compiled kernels should be used now (see the module policy).

    Returns
    -------
    bool
        numba imports, ``ROBUSTSETS_JIT`` is not off (at the entry of the outermost
        :func:`pinned` call, if one is running) and no :func:`disabled` block is active.
        O(1) (one environment lookup, none inside a pinned call).
    """
    if _off_depth:
        return False
    if _pinned is not None:
        return _pinned
    return _environment_allows()


def _environment_allows() -> bool:
    raw = _env_value()
    if raw is not None and raw.strip().lower() in _OFF_VALUES:
        return False
    return available()


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Within this block every caller takes its NumPy path (used by the tests).

    Returns
    -------
    contextlib.AbstractContextManager
        A context manager; blocks nest.
    """
    global _off_depth
    _off_depth += 1
    try:
        yield
    finally:
        _off_depth -= 1


_F = TypeVar("_F", bound=Callable[..., Any])


def pinned(func: _F) -> _F:
    """Decorator: the environment is read once per call of ``func``, not at every switch.

    Parameters
    ----------
    func
        A function (the solvers' ``solve`` and ``step``).

    Returns
    -------
    callable
        ``func`` wrapped: within the outermost pinned call :func:`enabled` returns
        the verdict of ``ROBUSTSETS_JIT`` and numba's availability taken at its entry
        (a change of the variable during the call is seen by the next call);
        :func:`disabled` blocks entered inside still turn the kernels off.  Cost: one
        environment lookup per outermost call.
    """

    @wraps(func)
    def call(*args: Any, **kwargs: Any) -> Any:
        global _pinned
        if _pinned is not None:
            return func(*args, **kwargs)
        _pinned = _environment_allows()
        try:
            return func(*args, **kwargs)
        finally:
            _pinned = None

    return call  # type: ignore[return-value]


def numba() -> Any:
    """The numba module.

    Returns
    -------
    module
        ``numba``.

    Raises
    ------
    ImportError
        When numba is not installed.
    """
    if not available():
        raise ImportError("numba is not installed (pip install numba)")
    return _numba


def cache_dir() -> Path:
    """Directory for generated kernel sources and their numba caches.

    Returns
    -------
    pathlib.Path
        ``$ROBUSTSETS_CACHE_DIR/jit`` when set, else ``$XDG_CACHE_HOME/robustsets/jit`` or
        ``~/.cache/robustsets/jit``; when none of these is writable, a directory under the
        system temporary directory.  Deleting it is safe (kernels are rebuilt on demand).

    Raises
    ------
    OSError
        When no candidate directory is writable.
    """
    env = os.environ.get(_CACHE_ENV)
    if env:
        cands = [Path(env)]
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        cands = [Path(base) / "robustsets"]
    user = os.getuid() if hasattr(os, "getuid") else "user"
    cands.append(Path(tempfile.gettempdir()) / f"robustsets-{user}")
    for d in cands:
        try:
            (d / "jit").mkdir(parents=True, exist_ok=True)
            if os.access(d / "jit", os.W_OK):
                return d / "jit"
        except OSError:
            continue
    raise OSError(f"no writable cache directory for compiled kernels (set {_CACHE_ENV})")


_MODULES: dict[str, ModuleType] = {}


def module_from_source(source: str, tag: str) -> ModuleType:
    """Import ``source`` as a module stored in :func:`cache_dir` under a content hash.

    Parameters
    ----------
    source
        Python source of the module.
    tag
        A readable prefix of the file name.

    Returns
    -------
    module
        The imported module (one per source and process).

    Notes
    -----
    The same source always maps to the same file (written atomically once), so numba's
    on-disk cache of the functions in it survives between processes.
    """
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    name = f"_rs_{tag}_{digest}"
    mod = _MODULES.get(name)
    if mod is not None:
        return mod
    path = cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - importlib contract
        raise ImportError(f"cannot load generated kernel module {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _MODULES[name] = mod
    return mod


from .warmup import warm_up as warm_up  # noqa: E402  (warmup needs the names above)
