"""Verification at scale (issue 10): controllers.verification.verify, replay, reports,
the Dask backend (same result as local for the same seed) and `robustsets verify`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import robustsets as rs
from controllers import OptimizationFreeController
from controllers.robust import BangBang, UniformInW
from controllers.verification import load_report, replay, verify
from robustsets.errors import DimensionMismatchError, FileFormatError, InvalidInputError

sys.path.insert(0, str(Path(__file__).parent / "robust"))
from robust_testlib import A_FIN, B_FIN, BW_FIN, K_FIN, N_FIN, fin_omega, fin_W

W_SCALAR = rs.Polytope.from_vrep([[0.2], [-0.2]])
W_BIG = rs.Polytope.from_vrep([[0.6], [-0.6]])


@pytest.fixture(scope="module")
def fin() -> OptimizationFreeController:
    return OptimizationFreeController(A_FIN, B_FIN, K_FIN, fin_W(), fin_omega(), N_FIN,
                                      on_violation="ignore")


@pytest.fixture(scope="module")
def x0(fin: OptimizationFreeController) -> np.ndarray:
    return 0.9 * fin.region_of_attraction().vertices[2]


def test_matches_simulate_batch_and_theorem(fin, x0) -> None:
    """Inside W nothing fails (Thm 4.2.1); per-trial margins equal simulate_batch's on
    the same seed stream."""
    rep = verify(fin, None, BangBang(W_SCALAR), 3000, 120, x0=x0, E=BW_FIN, seed=3,
                 batch_size=1000)
    assert rep.passed and rep.violations == 0 and not rep.failures
    assert rep.min_margin > -1e-9
    ref = fin.simulate_batch(x0, BangBang(W_SCALAR), 120, trials=1000, E=BW_FIN,
                             seed=np.random.SeedSequence(3, spawn_key=(1, 1)))
    assert np.allclose(rep.margins[1000:2000], ref.margins, atol=1e-12)
    # everything reaches X_f (Thm 4.2.2: d(x, F_K) -> 0 and F_K ⊆ X_f here)
    assert rep.reached_fraction == 1.0
    assert 0 < rep.max_time_to_target <= 120


def test_failures_are_saved_and_replay_through_the_online_law(fin, x0, tmp_path) -> None:
    rep = verify(fin, None, BangBang(W_BIG), 400, 80, x0=x0, E=BW_FIN, seed=5,
                 batch_size=150, max_failures=4)
    assert not rep.passed and rep.min_margin < 0
    assert len(rep.failures) == 4
    assert rep.failures[0].margin == pytest.approx(rep.min_margin)
    for f in rep.failures:
        res = replay(f, fin, E=BW_FIN)        # the controller's own __call__, one by one
        assert res.min_margin == pytest.approx(f.margin, abs=1e-9)
        assert res.violations >= 1
        assert np.argmax(np.any(res.margins < -1e-9, axis=1)) == f.step
        assert f.trial == f.batch * 150 + f.index
    path = rep.save(tmp_path / "report.json")
    back = load_report(path)
    assert back.summary() == json.loads(path.read_text())["summary"]
    assert np.array_equal(back.failures[0].w, rep.failures[0].w)
    assert replay(back.failures[0], fin, E=BW_FIN).min_margin == pytest.approx(
        rep.min_margin, abs=1e-9)


def test_result_depends_on_seed_not_on_execution(fin, x0) -> None:
    a = verify(fin, None, UniformInW(W_SCALAR), 500, 40, x0=x0, E=BW_FIN, seed=9,
               batch_size=128)
    b = verify(fin, None, UniformInW(W_SCALAR), 500, 40, x0=x0, E=BW_FIN, seed=9,
               batch_size=128)
    c = verify(fin, None, UniformInW(W_SCALAR), 500, 40, x0=x0, E=BW_FIN, seed=10,
               batch_size=128)
    assert np.array_equal(a.margins, b.margins) and np.array_equal(a.reach_step, b.reach_step)
    assert not np.array_equal(a.reach_step, c.reach_step)


def test_sampled_initial_states_and_model_mismatch(fin) -> None:
    R = fin.region_of_attraction()
    rep = verify(fin, None, BangBang(W_SCALAR), 60, 60, x0=R, E=BW_FIN, seed=1,
                 batch_size=25)
    assert rep.passed                       # every x0 in R is safe (Thm 4.2.1)
    # a plant 30% more sensitive to the input: same law, other dynamics
    plant = (A_FIN, 1.3 * B_FIN, BW_FIN)
    mis = verify(fin, plant, BangBang(W_SCALAR), 60, 60, x0=R, seed=1, batch_size=25)
    assert mis.trials == 60 and np.all(np.isfinite(mis.margins))
    assert not np.array_equal(mis.margins, rep.margins)


def test_given_sequences_and_per_trial_controllers(fin, x0) -> None:
    rng = np.random.default_rng(0)
    w = rng.uniform(-0.2, 0.2, size=(20, 30, 1))
    rep = verify(fin, None, w, 20, 30, x0=x0, E=BW_FIN, batch_size=7)
    ref = fin.simulate_batch(x0, w, 30, E=BW_FIN)
    assert np.allclose(rep.margins, ref.margins, atol=1e-12)

    class Wrapped:                           # any controller: the per-trial loop
        def __init__(self, inner):
            self.inner, self.Omega, self.A, self.B = inner, inner.Omega, inner.A, inner.B

        def reset(self, x):
            return self.inner.reset(x)

        def __call__(self, x):
            return self.inner(x)

    loop = verify(Wrapped(fin), (A_FIN, B_FIN, BW_FIN), w, 20, 30, x0=x0, batch_size=7,
                  target=fin.terminal_set)
    assert np.allclose(loop.margins, rep.margins, atol=1e-9)
    assert np.array_equal(loop.reach_step, rep.reach_step)


def test_progress_bar_goes_to_stderr_and_changes_nothing(fin, x0, capsys) -> None:
    w = np.random.default_rng(1).uniform(-0.2, 0.2, size=(12, 20, 1))
    quiet = verify(fin, None, w, 12, 20, x0=x0, E=BW_FIN, batch_size=4)
    shown = verify(fin, None, w, 12, 20, x0=x0, E=BW_FIN, batch_size=4, progress=True)
    out, err = capsys.readouterr()
    assert out == "" and "verify (batches)" in err and "3/3" in err
    assert np.array_equal(shown.margins, quiet.margins)

    class Wrapped:                           # the per-trial path counts trials
        def __init__(self, inner):
            self.inner, self.Omega, self.A, self.B = inner, inner.Omega, inner.A, inner.B

        def reset(self, x):
            return self.inner.reset(x)

        def __call__(self, x):
            return self.inner(x)

    verify(Wrapped(fin), (A_FIN, B_FIN, BW_FIN), w, 12, 20, x0=x0, batch_size=4,
           progress=True)
    err = capsys.readouterr().err
    assert "verify (trials)" in err and "12/12" in err and "0 failing" in err


@pytest.mark.parametrize("kwargs,exc,match", [
    ({"trials": 0}, InvalidInputError, "trials"),
    ({"backend": "spark"}, InvalidInputError, "backend"),
    ({"x0": np.zeros(3)}, DimensionMismatchError, "x0"),
    ({"disturbance": np.zeros((5, 2, 1))}, InvalidInputError, "disturbance"),
    ({"seed": -1}, InvalidInputError, "seed"),
    ({"E": np.ones((2, 2))}, DimensionMismatchError, "components|E"),
])
def test_bad_arguments(fin, x0, kwargs, exc, match) -> None:
    args = dict(plant=None, disturbance=BangBang(W_SCALAR), trials=10, steps=5, x0=x0,
                E=BW_FIN)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        verify(fin, **args)


def test_load_report_errors(tmp_path) -> None:
    with pytest.raises(FileFormatError, match="no such file"):
        load_report(tmp_path / "none.json")
    (tmp_path / "x.json").write_text('{"format": "other"}')
    with pytest.raises(FileFormatError, match="format"):
        load_report(tmp_path / "x.json")


# ------------------------------------------------------------------ Dask
@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_result(fin, x0) -> None:
    import distributed  # the dev extra installs it: these tests never skip

    local = verify(fin, None, BangBang(W_BIG), 900, 60, x0=x0, E=BW_FIN, seed=4,
                   batch_size=200, max_failures=3)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = verify(fin, None, BangBang(W_BIG), 900, 60, x0=x0, E=BW_FIN, seed=4,
                        batch_size=200, max_failures=3, backend="dask", scheduler=client)
    assert remote.backend == "dask"
    assert np.array_equal(local.margins, remote.margins)
    assert np.array_equal(local.violating_steps, remote.violating_steps)
    assert np.array_equal(local.reach_step, remote.reach_step)
    assert [f.trial for f in local.failures] == [f.trial for f in remote.failures]
    assert np.array_equal(local.failures[0].w, remote.failures[0].w)


@pytest.mark.slow
def test_dask_own_cluster_with_processes_by_address(fin, x0) -> None:
    import distributed  # the dev extra installs it: these tests never skip

    local = verify(fin, None, UniformInW(W_SCALAR), 300, 30, x0=x0, E=BW_FIN, seed=2,
                   batch_size=100)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = verify(fin, None, UniformInW(W_SCALAR), 300, 30, x0=x0, E=BW_FIN, seed=2,
                        batch_size=100, backend="dask", scheduler=cluster.scheduler_address)
    assert np.array_equal(local.margins, remote.margins)


# ------------------------------------------------------------------ robustsets verify
def _verify_file(tmp_path: Path, **changes) -> Path:
    bw = BW_FIN[:, 0]
    data = {"problem": "verify", "title": "fin stabilizer",
            "A": A_FIN.tolist(), "B": B_FIN.tolist(), "K": K_FIN.tolist(),
            "W": {"vrep": [(0.2 * bw).tolist(), (-0.2 * bw).tolist()]},
            "Omega": {"hrep": {"A": fin_omega().A.tolist(), "b": fin_omega().b.tolist()}},
            "N": N_FIN, "x0": [[0.2, 0.0]], "E": BW_FIN.tolist(),
            "Wd": {"box": {"lower": [-0.2], "upper": [0.2]}},
            "trials": 300, "steps": 60, "seed": 1, "batch_size": 100}
    data.update(changes)
    f = tmp_path / "verify.json"
    f.write_text(json.dumps(data))
    return f


def test_cli_verify_passes_and_writes_the_report(tmp_path, capsys, monkeypatch) -> None:
    from cases.cli import main
    monkeypatch.chdir(tmp_path)
    f = _verify_file(tmp_path)
    assert main(["verify", str(f), "--out", "rep.json"]) == 0
    out = capsys.readouterr().out
    assert "violating trials" in out and "wrote rep.json" in out
    rep = load_report(tmp_path / "rep.json")
    assert rep.passed and rep.trials == 300
    assert main(["verify", str(f), "--out", "rep.json"]) == 2      # exists, no --force
    assert "--force" in capsys.readouterr().err


def test_cli_verify_failures_exit_1_and_replay(tmp_path, capsys, monkeypatch, fin) -> None:
    from cases.cli import main
    monkeypatch.chdir(tmp_path)
    f = _verify_file(tmp_path, Wd={"box": {"lower": [-0.6], "upper": [0.6]}},
                     options={"generator": "bangbang", "max_failures": 2})
    assert main(["verify", str(f), "--out", "bad.json", "--trials", "50"]) == 1
    assert "violate the constraints" in capsys.readouterr().err
    rep = load_report(tmp_path / "bad.json")
    assert rep.trials == 50 and len(rep.failures) == 2
    res = replay(rep.failures[0], fin, E=BW_FIN)
    assert res.min_margin == pytest.approx(rep.failures[0].margin, abs=1e-9)


@pytest.mark.parametrize("changes,fragment", [
    ({"options": {"generator": "gauss"}}, r"options\.generator"),
    ({"options": {"bogus": 1}}, r"options\.bogus"),
    ({"x0": [[0.2, 0.0, 1.0]]}, r"field 'x0'"),
    ({"trials": 0}, r"field 'trials'"),
    ({"Wd": None}, r"field 'Wd'"),
])
def test_cli_verify_bad_files(tmp_path, capsys, monkeypatch, changes, fragment) -> None:
    import re

    from cases.cli import main
    monkeypatch.chdir(tmp_path)
    f = _verify_file(tmp_path, **changes)
    assert main(["verify", str(f)]) == 2
    err = capsys.readouterr().err
    assert re.search(fragment, err), err
