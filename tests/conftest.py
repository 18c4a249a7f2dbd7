"""Shared test configuration: the Hypothesis profiles, the NMPC kernel warm-up and the
scratch folder of the command-line tests.

The README's test command (and so CI on a clean clone) runs the deterministic ``ci``
profile: every property test draws the same examples on every run, so a run that was
green stays green and a failure is reproducible.  ``HYPOTHESIS_PROFILE=explore`` draws
fresh random examples (use it to hunt for new counterexamples; a failure it finds
belongs in the tests as an ``@example``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

_EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A scratch working folder holding copies of the shipped example problems, with no
    display (the command-line tests write PNG files headless)."""
    for f in _EXAMPLES.glob("*.json"):
        shutil.copy(f, tmp_path / f.name)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    return tmp_path


def _warm_compiled_kernels() -> str:
    """Compile (or load from the disk cache) the NMPC kernels that most tests use.

    numba compiles a kernel at its first call: without this warm-up the engine kernels
    (~17 s cold) and the test library's models (~5 s each) would land in the duration of
    whichever test happened to run first.
    :class:`~controllers.nmpc.compiled.warmup.EngineWarmUp` compiles the engine kernels in
    a child process while this one traces and builds the two models (on 2 cores the cold
    warm-up takes about as long as the engine kernels alone); the solves then only load
    them.  Runs once, in the process that starts the session (with
    pytest-xdist, in the controller, before the workers start; they then load the kernels
    from numba's disk cache).
    """
    import time

    import numpy as np

    from controllers.nmpc import ActiveSetSQP, compiled
    from controllers.nmpc.compiled.warmup import EngineWarmUp

    if not compiled.enabled():
        return "compiled NMPC kernels off (numba missing or ROBUSTSETS_JIT=0)"
    import sys

    t0 = time.perf_counter()
    job = EngineWarmUp.start()  # the child compiles while the models are traced and built
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "nmpc"))
    from nmpc_testlib import pendulum_ocp, ship_ocp

    problems = ((pendulum_ocp(N=8), np.array([np.pi - 0.2, 0.0, 0.0, 0.0])),
                (ship_ocp(N=8), np.array([1.0, 1.0, 0.0, 0.0, 0.3])))
    report = job.finish(*(ocp for ocp, _ in problems))
    for ocp, x0 in problems:
        ActiveSetSQP(ocp).solve(x0)  # loads the engine kernels (or compiles what is left)
    return (f"compiled NMPC kernels warmed in {time.perf_counter() - t0:.1f} s "
            f"(engine kernels: {report.engine}"
            + (f", {report.engine_seconds:.1f} s in a child process" if report.engine_seconds
               else "") + ")")


def _runs_nmpc_tests(args: list[str]) -> bool:
    """True when the selected paths may hold NMPC tests (the whole suite, or nmpc/cases)."""
    paths = [a.split("::")[0] for a in args if not a.startswith("-")]
    if not paths:
        return True
    root = os.path.dirname(os.path.abspath(__file__))
    for p in paths:
        full = os.path.abspath(p)
        rel = os.path.relpath(full, root)  # "nmpc" in the checkout's own path does not count
        if (full == root or root.startswith(full + os.sep) or "nmpc" in rel
                or rel.split(os.sep)[0] == "cases"):
            return True
    return False


def pytest_sessionstart(session) -> None:
    if hasattr(session.config, "workerinput"):
        return  # an xdist worker: the controller warmed the kernels before starting it
    if os.environ.get("ROBUSTSETS_TEST_WARMUP", "1") == "0":
        return
    if not _runs_nmpc_tests(list(session.config.args)):
        return
    line = _warm_compiled_kernels()
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(line)
