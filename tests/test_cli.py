"""The ``robustsets`` command line, driven as a user would: every command, every exit code,
malformed files, and round trips of set files.

Most tests call ``main(argv)`` in-process (fast); two run the installed console script in a
subprocess.  Results are checked against the library called directly and against
independent invariance/containment tests by support functions.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest

import robustsets as rs
from cases import cli
from cases.problems import load_problem

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
TOL = 1e-7


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def load_set(path):
    return rs.Polytope.from_dict(json.loads(Path(path).read_text()))


def is_png(path):
    return Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def rpi_violation(P, A, W=None):
    """max_i h_P(A^T a_i) + h_W(a_i) - b_i over the facets of P (<= 0 iff A P ⊕ W ⊆ P)."""
    H, h = P.A, P.b
    lhs = np.asarray(P.support(H @ A))
    if W is not None:
        lhs = lhs + np.asarray(W.support(H))
    return float(np.max(lhs - h))


def write(path, data):
    Path(path).write_text(json.dumps(data))
    return str(path)


# ------------------------------------------------------------------------ help & usage

def test_top_level_help_lists_every_command(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for name in ("plot", "mrpi", "maxrpi", "mria", "roa", "nstep", "template", "figures", "demo"):
        assert name in out
    assert "exit codes" in out


@pytest.mark.parametrize("command", ["plot", "mrpi", "maxrpi", "mria", "roa", "nstep", "template",
                                     "figures", "demo"])
def test_every_command_has_help_with_an_example(capsys, command):
    code, out, _ = run(capsys, command, "--help")
    assert code == 0
    assert f"robustsets {command}" in out
    assert "example" in out


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and rs.__version__ in out


def test_no_command_is_a_usage_error(capsys):
    code, out, err = run(capsys)
    assert code == 2 and out == ""
    assert err.startswith("usage: robustsets")
    assert "robustsets: error: the following arguments are required: COMMAND" in err


def test_unknown_command_is_a_usage_error(capsys):
    code, _, err = run(capsys, "frobnicate")
    assert code == 2 and "invalid choice" in err


def test_missing_argument_is_a_usage_error(capsys):
    code, _, err = run(capsys, "mrpi")
    assert code == 2 and "PROBLEM" in err


# ------------------------------------------------------------------------ malformed input

def _bad(capsys, work, data_or_text, command="mrpi", *extra):
    f = work / "bad.json"
    if isinstance(data_or_text, str):
        f.write_text(data_or_text)
    else:
        f.write_text(json.dumps(data_or_text))
    code, out, err = run(capsys, command, str(f), *extra)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert "bad.json" in err
    assert not list(work.glob("bad_*")), "no output may be written for a bad file"
    return lines[0]


def _mrpi_data():
    return json.loads((EXAMPLES / "mrpi.json").read_text())


def test_bad_file_missing_field(capsys, work):
    d = _mrpi_data()
    del d["W"]
    assert "field 'W': missing" in _bad(capsys, work, d)


def test_bad_file_wrong_shape(capsys, work):
    d = _mrpi_data()
    d["A"] = [[1, 0, 0], [0, 1, 0]]
    assert "field 'A'" in _bad(capsys, work, d)


def test_bad_file_set_of_wrong_dimension(capsys, work):
    d = _mrpi_data()
    d["W"] = {"box": {"lower": [-1, -1, -1], "upper": [1, 1, 1]}}
    line = _bad(capsys, work, d)
    assert "field 'W': set has dimension 3, expected n = 2" in line


def test_bad_file_nan(capsys, work):
    text = (EXAMPLES / "mrpi.json").read_text().replace("-0.4", "NaN")
    assert "field 'A': contains NaN" in _bad(capsys, work, text)


def test_bad_file_not_json(capsys, work):
    assert "not valid JSON" in _bad(capsys, work, "problem: mrpi\nA: [[1]]\n")


def test_bad_file_empty(capsys, work):
    assert "not valid JSON" in _bad(capsys, work, "")


def test_bad_file_wrong_kind(capsys, work):
    line = _bad(capsys, work, _mrpi_data(), "roa")
    assert "field 'problem'" in line and "robustsets mrpi" in line


def test_bad_option_is_named(capsys, work):
    d = _mrpi_data()
    d["options"] = {"no_such_keyword": 3}
    line = _bad(capsys, work, d)
    assert "field 'options.no_such_keyword'" in line
    # the message lists the keywords mrpi() takes besides the problem's fields
    import inspect
    known = [k for k, p in inspect.signature(rs.mrpi).parameters.items()
             if p.kind is p.KEYWORD_ONLY and k not in ("progress", "return_diagnostics")]
    assert known and all(k in line for k in known)


def test_missing_problem_file(capsys, work):
    code, _, err = run(capsys, "mrpi", "nowhere.json")
    assert code == 2 and "nowhere.json: no such file" in err and "Traceback" not in err


def test_debug_shows_the_traceback(capsys, work):
    d = _mrpi_data()
    del d["A"]
    f = write(work / "bad.json", d)
    code, _, err = run(capsys, "mrpi", f, "--debug")
    assert code == 2
    assert "Traceback" in err and "FileFormatError" in err
    code, _, err = run(capsys, "--debug", "mrpi", f)
    assert code == 2 and "Traceback" in err


def test_bad_style_and_project_arguments(capsys, work):
    code, _, err = run(capsys, "plot", "x.json", "--style", "alpha")
    assert code == 2 and "KEY=VALUE" in err
    code, _, err = run(capsys, "plot", "x.json", "--project", "1,a")
    assert code == 2 and "coordinate numbers" in err
    code, _, err = run(capsys, "plot", "x.json", "--project", "1,1")
    assert code == 2 and "distinct" in err
    code, _, err = run(capsys, "plot", "x.json", "--project", "0,1")
    assert code == 2 and "x1 is 1" in err


# ------------------------------------------------------------------------ computing commands

def test_mrpi_writes_an_invariant_set_equal_to_the_library_result(capsys, work):
    code, out, err = run(capsys, "mrpi", "mrpi.json")
    assert code == 0, err
    assert "converged" in out and "alpha" in out
    assert "wrote mrpi_set.json" in out
    F = load_set(work / "mrpi_set.json")
    assert is_png(work / "mrpi_set.png")
    pb = load_problem(work / "mrpi.json")
    A, W = pb.values["A"], pb.values["W"]
    assert rpi_violation(F, A, W) <= TOL            # A F ⊕ W ⊆ F
    assert rs.mrpi(A, W, epsilon=pb.values["epsilon"]).equals(F)
    assert W <= F


def test_outputs_are_never_overwritten_without_force(capsys, work):
    assert run(capsys, "mrpi", "mrpi.json", "--out", "res/F")[0] == 0
    before = (work / "res" / "F.json").read_text()
    code, _, err = run(capsys, "mrpi", "mrpi.json", "--out", "res/F.json")
    assert code == 2 and "already exist" in err and "--force" in err
    assert (work / "res" / "F.json").read_text() == before
    code, out, _ = run(capsys, "mrpi", "mrpi.json", "--out", "res/F", "--force")
    assert code == 0 and "res/F.png" in out


def test_maxrpi_with_gain_and_input_constraints(capsys, work):
    code, out, err = run(capsys, "maxrpi", "maxrpi.json", "--progress")
    assert code == 0, err
    assert "determination index" in out
    O_ = load_set(work / "maxrpi_set.json")
    pb = load_problem(work / "maxrpi.json")
    v = pb.values
    Acl = v["A"] + v["B"] @ v["K"]
    # independent checks: invariance and constraint satisfaction by support functions
    assert rpi_violation(O_, Acl, v["W"]) <= TOL
    assert O_ <= v["X"]
    K = v["K"][0]
    assert O_.support(K) <= 1 + TOL and O_.support(-K) <= 1 + TOL
    # maximality: O equals the library's maximal set of the same data
    X = v["X"] & rs.Polytope.from_hrep(np.vstack([K, -K]), [1.0, 1.0])
    assert rs.max_rpi(Acl, X, v["W"]).equals(O_)


def test_roa_matches_the_controller_and_its_lp(capsys, work):
    from controllers import OptimizationFreeController

    code, out, err = run(capsys, "roa", "roa.json")
    assert code == 0, err
    assert "horizon N" in out
    R = load_set(work / "roa_set.json")
    v = load_problem(work / "roa.json").values
    Omega = rs.Polytope.box([-1, -5, -2], [1, 5, 2])          # U x X, u first
    ctrl = OptimizationFreeController(v["A"], v["B"], v["K"], v["W"], Omega, v["N"])
    assert ctrl.region_of_attraction().equals(R)
    # the one LP is feasible just inside the region and infeasible just outside
    from robustsets.errors import InfeasibleError
    c, _ = R.chebyshev_center()
    for vert in R.vertices[:4]:
        ctrl.reset(c + 0.98 * (vert - c))
        with pytest.raises(InfeasibleError):
            ctrl.reset(c + 1.05 * (vert - c))


def test_roa_with_omega_equals_roa_with_x_and_u(capsys, work):
    d = json.loads((work / "roa.json").read_text())
    del d["X"], d["U"]
    d["Omega"] = {"box": {"lower": [-1, -5, -2], "upper": [1, 5, 2]}}
    write(work / "roa_omega.json", d)
    assert run(capsys, "roa", "roa.json")[0] == 0
    assert run(capsys, "roa", "roa_omega.json")[0] == 0
    assert load_set(work / "roa_set.json").equals(load_set(work / "roa_omega_set.json"))


def test_mria(capsys, work):
    code, out, err = run(capsys, "mria", "mria.json")
    assert code == 0, err
    G = load_set(work / "mria_set.json")
    v = load_problem(work / "mria.json").values
    ref = rs.mria(v["A_L"], v["C"], v["W"], v["V"], tol=v["tol"])
    assert ref.equals(G)
    assert G.dim == 3                                   # lifted space (x, w_prev)
    assert "projection onto x1, x2" in out


def test_problem_with_a_set_file_field_round_trips(capsys, work):
    """The set written by one command is an input of the next (the `file` form)."""
    assert run(capsys, "mrpi", "mrpi.json")[0] == 0
    d = json.loads((work / "maxrpi.json").read_text())
    d["X"] = {"file": "mrpi_set.json"}
    del d["U"], d["B"], d["K"], d["W"]
    d["A"] = json.loads((work / "mrpi.json").read_text())["A"]
    write(work / "chain.json", d)
    code, _, err = run(capsys, "maxrpi", "chain.json")
    assert code == 0, err
    # F is invariant for the nominal loop, so the maximal PI subset of F is F itself
    assert load_set(work / "chain_set.json").equals(load_set(work / "mrpi_set.json"))


# ------------------------------------------------------------------------ exit code 1

def test_unstable_system_fails_with_code_1(capsys, work):
    d = _mrpi_data()
    d["A"] = [[1.1, 0.0], [0.0, 0.5]]
    code, _, err = run(capsys, "mrpi", write(work / "unstable.json", d))
    assert code == 1
    assert err.startswith("robustsets mrpi: failed:") and "Traceback" not in err
    assert not (work / "unstable_set.json").exists()


def test_not_converged_fails_with_code_1(capsys, work):
    th = 0.3
    d = {"problem": "maxrpi",
         "A": (0.99 * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])).tolist(),
         "X": {"box": {"lower": [-1, -0.2], "upper": [1, 0.2]}},
         "options": {"max_iter": 2}}
    code, _, err = run(capsys, "maxrpi", write(work / "slow.json", d))
    assert code == 1
    assert "not converged" in err and len(err.strip().splitlines()) == 1


def test_infeasible_design_fails_with_code_1(capsys, work):
    d = json.loads((work / "roa.json").read_text())
    d["W"] = {"box": {"lower": [-3, -3], "upper": [3, 3]}}
    code, _, err = run(capsys, "roa", write(work / "big_w.json", d))
    assert code == 1 and "robustsets roa: failed:" in err


# ------------------------------------------------------------------------ plot

def test_plot_round_trip_of_set_files(capsys, work):
    P = rs.Polytope.from_vrep([[0, 0], [2, 0], [0, 1]])
    Q = rs.Polytope.box([-1, -1], [1, 0.5])
    write(work / "P.json", P.to_dict())
    write(work / "Q.json", Q.to_dict())
    code, out, err = run(capsys, "plot", "P.json", "Q.json", "--out", "pq.png",
                         "--style", "alpha=0.3", "--title", "two sets")
    assert code == 0, err
    assert is_png(work / "pq.png")
    assert load_set(work / "P.json").equals(P)


def test_plot_without_display_writes_plot_png_and_refuses_to_overwrite(capsys, work):
    write(work / "P.json", rs.Polytope.box([0], [1]).to_dict())    # 1-D
    code, out, _ = run(capsys, "plot", "P.json")
    assert code == 0 and "plot.png" in out and is_png(work / "plot.png")
    code, _, err = run(capsys, "plot", "P.json")
    assert code == 2 and "plot.png already exists" in err
    assert run(capsys, "plot", "P.json", "--force")[0] == 0


def test_plot_opens_a_window_when_a_display_exists(capsys, work, monkeypatch):
    import matplotlib.pyplot as plt

    shown = []
    monkeypatch.setattr(cli, "_has_display", lambda: True)
    monkeypatch.setattr(cli, "_interactive_backend", lambda: True)
    monkeypatch.setattr(plt, "show", lambda *a, **k: shown.append(plt.gcf().axes))
    write(work / "P.json", rs.Polytope.box([0, 0], [1, 1]).to_dict())
    code, out, _ = run(capsys, "plot", "P.json")
    plt.close("all")
    assert code == 0 and len(shown) == 1 and shown[0]
    assert not (work / "plot.png").exists()


def test_plot_3d_and_projection(capsys, work):
    C = rs.Polytope.box([0, 0, 0], [1, 2, 3])
    write(work / "C.json", C.to_dict())
    assert run(capsys, "plot", "C.json", "--out", "c3.png")[0] == 0
    assert run(capsys, "plot", "C.json", "--project", "3,1", "--out", "c2.png")[0] == 0
    assert is_png(work / "c3.png") and is_png(work / "c2.png")
    code, _, err = run(capsys, "plot", "C.json", "--project", "1,6", "--out", "c5.png")
    assert code == 2 and "coordinate x6 does not exist" in err and "x1 to x3" in err


def test_plot_needs_project_above_three_dimensions(capsys, work):
    write(work / "H.json", rs.Polytope.box(np.zeros(4), np.ones(4)).to_dict())
    code, _, err = run(capsys, "plot", "H.json", "--out", "h.png")
    assert code == 2 and "--project" in err
    assert run(capsys, "plot", "H.json", "--project", "1,4", "--out", "h.png")[0] == 0


def test_plot_refuses_mixed_dimensions(capsys, work):
    write(work / "a.json", rs.Polytope.box([0], [1]).to_dict())
    write(work / "b.json", rs.Polytope.box([0, 0], [1, 1]).to_dict())
    code, _, err = run(capsys, "plot", "a.json", "b.json", "--out", "ab.png")
    assert code == 2 and "different dimensions" in err


@pytest.mark.parametrize("content, message", [
    ("{not json", "not valid JSON"),
    ("[]", "holds no set"),
    ("42", "expected a set object"),
    ('{"box": {"lower": [0, "x"], "upper": [1, 1]}}', "entries must be numbers"),
])
def test_plot_bad_set_files(capsys, work, content, message):
    (work / "s.json").write_text(content)
    code, _, err = run(capsys, "plot", "s.json", "--out", "s.png")
    assert code == 2 and message in err and "s.json" in err
    assert len(err.strip().splitlines()) == 1
    assert not (work / "s.png").exists()


def test_plot_set_file_with_nan_is_refused(capsys, work):
    d = rs.Polytope.box([0, 0], [1, 1]).to_dict()
    text = json.dumps(d)
    text = text.replace("1.0", "NaN", 1)
    (work / "n.json").write_text(text)
    code, _, err = run(capsys, "plot", "n.json", "--out", "n.png")
    assert code == 2 and "n.json" in err and "Traceback" not in err


def test_plot_missing_file(capsys, work):
    code, _, err = run(capsys, "plot", "missing.json")
    assert code == 2 and "missing.json: no such file" in err


# ------------------------------------------------------------------------ figures and demo

@pytest.fixture
def fake_figure(monkeypatch):
    """Register a small real figure generator under an unused number."""
    from cases import figures

    def gen(out_dir, *, quick=False):
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots()
        x = np.linspace(0, 1, 5 if quick else 50)
        ax.plot(x, x ** 2)
        return figures.save_figure(fig, "99.1", "parabola", out_dir, {"x": x, "y": x ** 2},
                                   {"points": x.size})

    monkeypatch.setitem(figures._REGISTRY, "99.1", (gen, "parabola"))
    return "99.1"


def test_figures_list(capsys, fake_figure):
    code, out, _ = run(capsys, "figures", "--list")
    assert code == 0 and "99.1" in out and "parabola" in out


def test_figures_generate_writes_png_beside_json(capsys, work, fake_figure):
    code, out, err = run(capsys, "figures", fake_figure, "--out", "figs", "--quick")
    assert code == 0, err
    assert is_png(work / "figs" / "fig_99_1.png")
    data = json.loads((work / "figs" / "fig_99_1.json").read_text())
    assert data["figure"] == "99.1" and len(data["data"]["x"]) == 5
    assert "points = 5" in out
    code, _, err = run(capsys, "figures", fake_figure, "--out", "figs")
    assert code == 2 and "--force" in err
    assert run(capsys, "figures", fake_figure, "--out", "figs", "--force")[0] == 0


def test_figures_usage_errors(capsys, work, fake_figure):
    code, _, err = run(capsys, "figures", "--out", "figs")
    assert code == 2 and "--all" in err
    code, _, err = run(capsys, "figures", "0.0", "--out", "figs")
    assert code == 2 and "unknown figure number(s) 0.0" in err and "99.1" in err
    code, _, err = run(capsys, "figures", "99.1", "--all", "--out", "figs")
    assert code == 2


def test_demo_refuses_to_overwrite_before_any_work(capsys, work):
    """The real run_demo checks its outputs first: an existing file is exit code 2."""
    (work / "d").mkdir()
    (work / "d" / "summary.json").write_text("{}")
    code, out, err = run(capsys, "demo", "--out", "d")
    assert code == 2
    assert err == f"robustsets demo: error: {Path('d') / 'summary.json'} already exists; " \
                  "pass --force to overwrite\n"
    assert (work / "d" / "summary.json").read_text() == "{}"


def test_demo_passes_its_options_to_run_demo(capsys, work, monkeypatch):
    """Wiring: --out (default ./robustsets-demo), --quick and --force reach run_demo, and
    the summary is printed to standard output.  (The full run is exercised by
    tests/test_fin_stabilizer.py and by CI's `robustsets demo` step.)"""
    from cases import demo
    calls = []

    def fake_run_demo(out_dir, *, quick=False, force=False, stream=None):
        calls.append((Path(out_dir), quick, force))
        stream.write("summary line\n")
        return {}

    monkeypatch.setattr(demo, "run_demo", fake_run_demo)
    code, out, _ = run(capsys, "demo")
    assert code == 0 and out == "summary line\n"
    assert run(capsys, "demo", "--out", "x", "--quick", "--force")[0] == 0
    assert calls == [(Path("robustsets-demo"), False, False), (Path("x"), True, True)]


# ------------------------------------------------------------------------ one message format

MESSAGE = re.compile(r"^robustsets (plot|mrpi|maxrpi|mria|roa|figures|demo|verify): "
                     r"(error|bad input|failed|not converged): \S")


@pytest.mark.parametrize("argv, code", [
    (["mrpi", "nowhere.json"], 2),                          # missing file
    (["roa", "mrpi.json"], 2),                              # wrong command for the file
    (["plot", "missing.json"], 2),
    (["figures", "--out", "figs"], 2),                      # nothing named
    (["verify", "mrpi.json"], 2),
])
def test_every_error_is_one_line_in_one_format(capsys, work, argv, code):
    got, out, err = run(capsys, *argv)
    assert got == code
    assert len(err.splitlines()) == 1 and MESSAGE.match(err), err


def test_refusals_to_overwrite_read_alike(capsys, work):
    """plot, a computing command, figures, demo and verify refuse in the same words."""
    (work / "d").mkdir()
    for name in ("x.png", "mrpi_set.json", "d/summary.json", "r.json"):
        (work / name).write_text("keep")
    write(work / "P.json", rs.Polytope.box([0, 0], [1, 1]).to_dict())
    cases = [(["plot", "P.json", "--out", "x.png"], "x.png"),
             (["mrpi", "mrpi.json"], "mrpi_set.json"),
             (["demo", "--out", "d"], str(Path("d") / "summary.json")),
             (["verify", "verify.json", "--out", "r.json"], "r.json")]
    for argv, name in cases:
        code, _, err = run(capsys, *argv)
        assert code == 2
        assert err == f"robustsets {argv[0]}: error: {name} already exists; pass --force " \
                      "to overwrite\n", err
    assert all((work / n).read_text() == "keep" for n in ("x.png", "mrpi_set.json", "r.json"))


def test_wrong_command_suggests_the_path_as_given(capsys, work):
    (work / "sub").mkdir()
    shutil.copy(work / "mrpi.json", work / "sub" / "F.json")
    code, _, err = run(capsys, "roa", "sub/F.json")
    assert code == 2 and "run 'robustsets mrpi sub/F.json'" in err


def test_default_output_names_do_not_repeat_the_command(capsys, work):
    assert run(capsys, "maxrpi", "maxrpi.json")[0] == 0
    assert (work / "maxrpi_set.json").exists() and (work / "maxrpi_set.png").exists()
    assert not list(work.glob("*maxrpi_maxrpi*"))


def test_problem_plots_label_axes_x1_x2(capsys, work, monkeypatch):
    figs = []
    real = cli._new_figure

    def spy(ndim):
        fig, ax = real(ndim)
        figs.append(ax)
        return fig, ax

    monkeypatch.setattr(cli, "_new_figure", spy)
    assert run(capsys, "mria", "mria.json")[0] == 0          # lifted 3-D, x drawn
    write(work / "C.json", rs.Polytope.box([0, 0, 0], [1, 2, 3]).to_dict())
    assert run(capsys, "plot", "C.json", "--project", "3,1", "--out", "c.png")[0] == 0
    assert (figs[0].get_xlabel(), figs[0].get_ylabel()) == ("x1", "x2")
    assert (figs[1].get_xlabel(), figs[1].get_ylabel()) == ("x3", "x1")
    # and the drawn projection is the one named: x3 spans [0, 3] on the horizontal axis
    assert figs[1].get_xlim()[1] >= 3 - 1e-9 and figs[1].get_ylim()[1] < 2


def test_margin_is_rounded_at_the_tolerance():
    assert cli._margin(-1.66533e-16, 1e-9) == "0"
    assert cli._margin(3e-10, 1e-9) == "0"
    assert cli._margin(-2.4e-9, 1e-9) == "-2e-09"
    assert cli._margin(0.0612345678, 1e-9) == "0.06123"
    assert cli._margin(-0.25, 1e-6) == "-0.25"


def test_verify_prints_counts_fractions_and_units(capsys, work):
    code, out, err = run(capsys, "verify", "verify.json", "--trials", "40", "--out", "r.json")
    assert code == 0, err
    lines = {ln.split("  ")[1].strip(): ln.split("  ", 2)[2].strip()
             for ln in out.splitlines() if ln.startswith("  ")}
    assert lines["violating trials"] == "0 of 40 (0 %)"
    assert re.fullmatch(r"0 of \d+ \(0 %\)", lines["violating steps"])
    margin = lines["smallest constraint margin"]
    assert "rounded at the feasibility tolerance 1e-09" in margin
    assert "e-1" not in margin.split()[0]           # no round-off digits below 1e-9
    from controllers.verification import load_report
    rep = load_report(work / "r.json")
    assert float(margin.split()[0]) == pytest.approx(float(np.min(rep.margins)), abs=1e-9)
    if rep.has_target:
        reached = int(np.count_nonzero(rep.reach_step >= 0))
        assert lines["trials reaching the target set"].startswith(f"{reached} of 40 (")
    assert lines["time"].endswith("trials/s)") and " s (" in lines["time"]


# ------------------------------------------------------------------------ the console script

def _script():
    exe = Path(sysconfig.get_path("scripts")) / "robustsets"
    if not exe.exists():
        found = shutil.which("robustsets")
        if found is None:
            pytest.skip("the robustsets console script is not installed")
        exe = Path(found)
    return str(exe)


def test_console_script_help_and_bad_file(tmp_path):
    exe = _script()
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "figures" in r.stdout
    bad = tmp_path / "bad.json"
    bad.write_text('{"problem": "mrpi", "A": [[0.5]]}')
    r = subprocess.run([exe, "mrpi", str(bad)], capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == "robustsets mrpi: error: bad.json: field 'W': missing " \
                               "(disturbance set (bounded, contains 0))"


def test_console_script_runs_a_problem(tmp_path):
    exe = _script()
    shutil.copy(EXAMPLES / "mrpi.json", tmp_path / "mrpi.json")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([exe, "mrpi", "mrpi.json", "--out", "F"], capture_output=True,
                       text=True, timeout=300, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([exe, "plot", "F.json", "--out", "F2.png"], capture_output=True,
                       text=True, timeout=300, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert is_png(tmp_path / "F2.png")
