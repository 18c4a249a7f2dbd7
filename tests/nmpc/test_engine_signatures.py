"""controllers.nmpc.compiled.engine_signatures: the recorded signature table of the warm-up.

What is compared: the table against what the warm-up's small problem's solves call from
Python in a fresh interpreter (recorded from the dispatchers, not from the table); the
signature syntax against numba's own parser (random argument types); the table's printed
source against the table; the claim protocol against two walkers from opposite ends.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.nmpc import compiled
from controllers.nmpc.compiled import engine_signatures as es
from controllers.nmpc.compiled import warmup

needs_numba = pytest.mark.skipif(not compiled.enabled(), reason="compiled path off")


def _types():
    from numba import types

    return types


_DTYPES = ("float64", "int64", "int32", "int8", "boolean")


@needs_numba
@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(_DTYPES), st.integers(0, 3)), max_size=8))
def test_signature_text_reads_back_to_the_same_types(spec):
    from numba.core.sigutils import normalize_signature

    types = _types()
    args = tuple(getattr(types, dt) if nd == 0 else types.Array(getattr(types, dt), nd, "C")
                 for dt, nd in spec)
    text = es.signature_text(args)
    assert tuple(normalize_signature(text)[0]) == args


@needs_numba
def test_a_none_argument_has_table_syntax():
    """backward's ``null_space`` None (a pruned branch) is written ``none`` and reads back."""
    from numba.core.sigutils import normalize_signature

    types = _types()
    args = (types.int64, types.float64[:, ::1], types.none)
    text = es.signature_text(args)
    assert text == "(int64, float64[:, ::1], none)"
    assert tuple(normalize_signature(text)[0]) == args


@needs_numba
@pytest.mark.parametrize("make", [
    lambda t: t.Array(t.float64, 2, "A"),
    lambda t: t.Array(t.float64, 2, "F"),
    lambda t: t.Array(t.float64, 1, "C", readonly=True),
    lambda t: t.literal(3),
    lambda t: t.UniTuple(t.int64, 2),
])
def test_types_the_engine_never_passes_are_refused(make):
    with pytest.raises(ValueError, match="no table syntax"):
        es.signature_text((make(_types()),))


@pytest.mark.parametrize("rows", [
    es.SIGNATURES,
    (("step_kernels.one", "(float64[:, ::1],)", 0.5), ("step_kernels.none", "()", 0.0)),
])
def test_the_printed_table_is_the_table(rows):
    ns: dict = {}
    exec(es.table_source(rows), {"Entry": es.Entry}, ns)
    assert ns["SIGNATURES"] == tuple(rows)


def test_the_table_is_sorted_heaviest_first_and_names_engine_kernels():
    seconds = [sec for _, _, sec in es.SIGNATURES]
    assert seconds == sorted(seconds, reverse=True)
    modules = {m.rsplit(".", 1)[1] for m in warmup.engine_kernel_modules()}
    assert es.SIGNATURES and all(name.split(".")[0] in modules for name, _, _ in es.SIGNATURES)


def test_claims_split_the_table_between_two_walkers(tmp_path):
    """The child and the caller, racing on one claim directory and each taking the next
    row nobody holds: every row is claimed exactly once."""
    n = 60
    got: dict[str, list[int]] = {"child": [], "caller": []}

    def walk(side: str) -> None:
        claim = warmup._claimer(str(tmp_path))
        got[side] += [i for i in range(n) if claim(i)]

    threads = [threading.Thread(target=walk, args=(side,)) for side in got]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(got["child"] + got["caller"]) == list(range(n))


@needs_numba
def test_compile_entries_skips_claimed_rows_and_reports_a_stale_one():
    name, sig, sec = es.SIGNATURES[-1]  # the cheapest kernel: compiled or loaded here
    stale = (name, "(float64, float64, float64, float64, float64, float64)", 0.0)
    asked: list[int] = []

    def claim(i: int) -> bool:
        asked.append(i)
        return i != 1  # "the other process" holds row 1

    compiled_, loaded, failed = es.compile_entries([stale, (name, sig, sec), (name, sig, sec)],
                                                   claim)
    assert asked == [0, 1, 2]
    assert compiled_ + loaded == [name]
    assert len(failed) == 1 and failed[0].startswith(name + "(float64")
    assert es.compile_entries([], None) == ([], [], [])


_RECORD_IN_A_FRESH_PROCESS = """
import json
from controllers.nmpc.compiled.engine_signatures import record
print("RS_ROWS " + json.dumps(record()))
"""


@needs_numba
def test_the_table_is_what_the_small_problem_calls():
    """In a fresh interpreter (this one has compiled other signatures), the roots the
    small problem's solves call -- loaded from the session's disk cache, or compiled --
    are exactly the table's rows.  Fails when a kernel's arguments or the solves' calls
    change without re-recording the table (python -m
    controllers.nmpc.compiled.engine_signatures)."""
    env = {k: v for k, v in os.environ.items() if k != "ROBUSTSETS_JIT"}
    out = subprocess.run([sys.executable, "-c", _RECORD_IN_A_FRESH_PROCESS],
                         capture_output=True, text=True, timeout=900, check=True, env=env)
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("RS_ROWS "))
    called = {(n, s) for n, s, _ in json.loads(line[len("RS_ROWS "):])}
    listed = {(n, s) for n, s, _ in es.SIGNATURES}
    assert called - listed == set(), "called, not in the table"
    assert listed - called == set(), "in the table, not called"
