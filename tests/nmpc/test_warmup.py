"""controllers.nmpc.compiled.warmup: the engine kernels compiled in a child process.

What is compared: the engine kernels the child reports (compiled or loaded from numba's
disk cache) against the kernels a pendulum MPC in a fresh interpreter actually calls
(found from the dispatchers' compiled signatures); the marker logic against a second call; and
the failure paths against a child that exits or hangs.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp, ship_ocp

from controllers.nmpc import compiled
from controllers.nmpc.compiled import warmup
from robustsets.errors import InvalidInputError

needs_numba = pytest.mark.skipif(not compiled.enabled(), reason="compiled path off")


@pytest.mark.parametrize("kw, word", [
    ({"engine": "sometimes"}, "engine"),
    ({"engine": None}, "engine"),
    ({"timeout": 0}, "timeout"),
    ({"timeout": -1.0}, "timeout"),
    ({"timeout": float("nan")}, "timeout"),
    ({"timeout": True}, "timeout"),
    ({"timeout": "10"}, "timeout"),
])
def test_bad_arguments_are_named(kw, word):
    with pytest.raises(InvalidInputError, match=word):
        warmup.warm_up(**kw)


def test_a_problem_that_is_not_one_is_named():
    with pytest.raises(InvalidInputError, match=r"problems\[1\].*dict"):
        warmup.warm_up(pendulum_ocp(N=4), {"N": 4})


def test_nothing_runs_with_the_compiled_path_off(monkeypatch):
    def no_child():
        raise AssertionError("a child was started with the compiled path off")

    monkeypatch.setattr(warmup, "_start_child", no_child)
    ocp = pendulum_ocp(N=4)
    with compiled.disabled():
        rep = warmup.warm_up(ocp, engine="always")
    assert rep.engine == "off" and rep.engine_seconds == 0.0
    assert len(rep.model_seconds) == 1
    assert ocp.model.kernels.mod is None  # nor was the model compiled


def test_engine_kernel_modules_are_the_kernel_files():
    names = warmup.engine_kernel_modules()
    assert "controllers.nmpc.compiled.recursion_kernels" in names
    assert "controllers.nmpc.compiled.model_kernels" not in names  # the source generator
    assert all(n.endswith("_kernels") for n in names)


#: a pendulum MPC in a fresh interpreter: prints the engine kernels it compiled or loaded
_MPC_IN_A_FRESH_PROCESS = """
import json, sys
import numpy as np
sys.path.insert(0, {testdir!r})
from nmpc_testlib import pendulum_ocp, ship_ocp
from controllers.nmpc import InPASQP
from controllers.nmpc.compiled import warmup
ocp = pendulum_ocp(N=10)
solver = InPASQP(ocp, raise_on_failure=False)
res = solver.solve(np.array([np.pi - 0.4, 0.0, 0.2, 0.0]))
for _ in range(3):
    res = solver.step(res.x[1] + 0.01)
print(json.dumps([name for name, disp in warmup._dispatchers() if disp.signatures]))
"""


@needs_numba
def test_child_covers_what_a_pendulum_mpc_calls():
    ocp = pendulum_ocp(N=10)  # the session's cache directory: its model is built there
    rep = warmup.warm_up(ocp, engine="always")
    assert rep.engine == "child", rep.error
    assert rep.engine_seconds > 0 and rep.engine_cpu_seconds > 0
    assert ocp.model.kernels.mod is not None  # the model was built in this process
    child = set(rep.compiled) | set(rep.loaded) | set(rep.here)
    # what a pendulum MPC calls, in a fresh interpreter (this one has run other tests,
    # whose kernels would count as the MPC's): the signatures it compiled or loaded
    code = _MPC_IN_A_FRESH_PROCESS.format(testdir=str(Path(__file__).resolve().parent))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=900, check=True)
    used = set(json.loads(out.stdout.strip().splitlines()[-1]))
    assert used, "the compiled path is on, so the MPC must have called engine kernels"
    # only the gradient assembly (reached through linearize with model kernels, which the
    # caller warms itself) may be missing from the child's list
    assert {n for n in used - child if not n.startswith("gradient_kernels.")} == set()
    assert not set(rep.compiled) & set(rep.loaded)
    # the marker written by the completed child makes the next call skip it; "never"
    # never starts it
    again = warmup.warm_up(ocp)
    assert again.engine == "cached" and again.engine_seconds == 0.0
    assert warmup.warm_up(engine="never").engine == "skipped"


def _fake_child(code: str, started: list | None = None):
    def start(*_args: object) -> subprocess.Popen[str]:
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        if started is not None:
            started.append(proc)
        return proc
    return start


@needs_numba
def test_a_failing_child_warns_and_says_why(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBUSTSETS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(warmup, "_start_child",
                        _fake_child("import sys; print('boom', file=sys.stderr); sys.exit(3)"))
    with pytest.warns(RuntimeWarning, match="code 3: boom"):
        rep = warmup.warm_up(engine="auto")
    assert rep.engine == "failed" and "boom" in rep.error
    with pytest.warns(RuntimeWarning):  # no marker after a failure: the child runs again
        assert warmup.warm_up(engine="auto").engine == "failed"


@needs_numba
def test_a_hanging_child_is_killed_at_the_timeout(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBUSTSETS_CACHE_DIR", str(tmp_path))
    started: list = []
    monkeypatch.setattr(warmup, "_start_child",
                        _fake_child("import time; time.sleep(600)", started))
    with pytest.warns(RuntimeWarning, match="did not finish in 0.5 s"):
        rep = warmup.warm_up(engine="always", timeout=0.5)
    assert rep.engine == "failed"
    assert started and started[0].poll() is not None  # killed, not left running


@needs_numba
def test_a_bad_problem_given_to_finish_stops_the_started_child(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBUSTSETS_CACHE_DIR", str(tmp_path))
    started: list = []
    monkeypatch.setattr(warmup, "_start_child",
                        _fake_child("import time; time.sleep(600)", started))
    job = warmup.EngineWarmUp.start("always")
    assert job.mode == "child" and started
    with pytest.raises(InvalidInputError, match=r"problems\[0\]"):
        job.finish("pendulum")
    assert started[0].poll() is not None  # not left running


def test_start_names_a_bad_engine_mode():
    with pytest.raises(InvalidInputError, match="engine"):
        warmup.EngineWarmUp.start("fast")


def test_back_propagation_is_warmed_only_for_problems_that_can_need_it():
    # pendulum_ocp has a cart-position state row: working rows can outnumber the input
    assert warmup.can_back_propagate(pendulum_ocp(N=4))
    assert not warmup.can_back_propagate(pendulum_ocp(N=4, cart_max=None))  # bounds only
    assert warmup._warm_back_propagation((pendulum_ocp(N=4, cart_max=None),)) == ()
    if compiled.enabled():
        names = warmup._warm_back_propagation((pendulum_ocp(N=4),))
        assert "back_propagation_kernels.chain" in names


@needs_numba
def test_the_null_space_signature_is_warmed_only_for_problems_that_can_need_it():
    """A single-input problem calls backward's signature without the null-space stage (the
    table's); a problem with two inputs and mixed rows calls the one with it, which the
    caller's warm-up compiles (or loads): its solves then add no signature."""
    from numba import types

    from controllers.nmpc import InPASQP
    from controllers.nmpc.compiled import recursion_kernels

    single = pendulum_ocp(N=4)
    assert not warmup.has_null_space_stages(single)
    assert warmup._warm_null_space((single,)) == ()
    ship = ship_ocp(N=10)
    assert warmup.has_null_space_stages(ship)
    assert warmup._warm_null_space((ship,)) == ("recursion_kernels.backward",)
    sigs = set(recursion_kernels.backward.signatures)
    assert any(s[-1] == types.boolean for s in sigs)
    assert any(s[-1] == types.none for s in sigs)
    res = InPASQP(ship, raise_on_failure=False).solve(np.array([3.0, 0.0, 1.0, 0.0, 0.25]))
    assert res.iterations > 0
    assert set(recursion_kernels.backward.signatures) == sigs


@needs_numba
def test_the_caller_compiles_the_rows_the_child_leaves(monkeypatch):
    """A child that claims no row (it reports at once): the caller compiles (here: loads
    from the session's cache) the whole signature table, and removes the claim
    directory."""
    from controllers.nmpc.compiled.engine_signatures import SIGNATURES

    result = json.dumps({"compiled": [], "loaded": [], "unused": [], "failed": [],
                         "problem_seconds": 0.0, "entered": 0.0, "ended": 0.0,
                         "cpu_seconds": 0.0})
    monkeypatch.setattr(warmup, "_start_child", _fake_child(
        f"print({warmup._RESULT + result!r})"))
    job = warmup.EngineWarmUp.start("always")
    claims = job.claims
    assert claims is not None and Path(claims).is_dir()
    rep = job.finish()
    assert rep.engine == "child" and rep.table_errors == ()
    assert {name for name, _, _ in SIGNATURES} <= set(rep.here)
    assert job.claims is None and not Path(claims).exists()


_CHILD_IMPORTS = """
import json, sys
from controllers.nmpc.compiled import warmup
for name in warmup.engine_kernel_modules():
    __import__(name)
import controllers.nmpc.compiled.engine_signatures
print(json.dumps(sorted(m for m in ("sympy", "robustsets", "controllers.nmpc.engine",
                                   "controllers.nmpc.problem") if m in sys.modules)))
"""


def test_the_child_imports_only_numba_and_the_kernel_modules():
    """The child's program (before its last line) with every kernel module imported:
    neither the solvers, sympy nor robustsets are loaded (they would cost the child
    ~1-2 s; numba itself imports SciPy when it is installed)."""
    head = warmup._CHILD_CODE.split("from {module}")[0]
    out = subprocess.run([sys.executable, "-c", head + _CHILD_IMPORTS], capture_output=True,
                         text=True, timeout=300, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


#: a fresh interpreter: warm_up, then the table rows whose signature is in this process
_LOADED_BY_WARM_UP = """
import json, sys
sys.path.insert(0, {testdir!r})
from numba.core.sigutils import normalize_signature
from nmpc_testlib import pendulum_ocp, ship_ocp
from controllers.nmpc.compiled import warmup
from controllers.nmpc.compiled.engine_signatures import SIGNATURES, _dispatcher
before = [name for name, sig, _ in SIGNATURES
          if tuple(normalize_signature(sig)[0]) in _dispatcher(name).overloads]
rep = warmup.warm_up(pendulum_ocp(N=10), engine={engine!r})
after = [name for name, sig, _ in SIGNATURES
         if tuple(normalize_signature(sig)[0]) in _dispatcher(name).overloads]
print(json.dumps({{"engine": rep.engine, "before": before, "after": after,
                  "here": list(rep.here)}}))
"""


@needs_numba
@pytest.mark.parametrize("engine", ["auto", "always"])
def test_warm_up_leaves_every_table_row_loaded_in_the_caller(engine):
    # "auto" after the warm-ups above: the marker exists ("cached", no child); "always":
    # a child, whose rows the caller then loads from the disk cache
    from controllers.nmpc.compiled.engine_signatures import SIGNATURES

    warmup.warm_up(engine="always")  # (the disk cache and the marker, for "auto")
    code = _LOADED_BY_WARM_UP.format(testdir=str(Path(__file__).resolve().parent),
                                     engine=engine)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=900, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["engine"] == ("cached" if engine == "auto" else "child")
    rows = sorted({name for name, _, _ in SIGNATURES})
    assert got["before"] == []  # nothing loaded before the call, in a fresh process
    assert sorted(set(got["after"])) == rows
    assert set(rows) <= set(got["here"])
