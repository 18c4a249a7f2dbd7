"""The command line on the scalable set layer: ``robustsets nstep``, ``robustsets template``,
``robustsets mrpi`` with a Zonotope W, and ``robustsets plot`` of Zonotope and
ProjectedPolytope set files.

Every computed set is read back with :func:`robustsets.load` and compared with the library
called directly, by support functions in random directions; invariance is checked by
support functions independently of the library's own check, and the implicit N-step set
of a planar system is compared with the explicit projection.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import robustsets as rs
from cases import _cli_draw, cli
from cases.problems import load_problem

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
TOL = 1e-6
MESSAGE = re.compile(r"^robustsets (plot|mrpi|nstep|template): "
                     r"(error|bad input|failed|not converged): \S")


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def apply_change(data, change):
    """Edit a problem dictionary in place: ``None`` deletes a field, a value sets it."""
    for k, val in change.items():
        if val is None:
            del data[k]
        else:
            data[k] = val


def write(path, data):
    Path(path).write_text(json.dumps(data))
    return str(path)


def directions(n, k=40, seed=0):
    D = np.random.default_rng(seed).standard_normal((k, n))
    return D / np.linalg.norm(D, axis=1)[:, None]


def assert_same_support(S, T, n, seed=0, k=40):
    D = directions(n, k, seed)
    np.testing.assert_allclose(np.asarray(S.support(D)), np.asarray(T.support(D)),
                               rtol=1e-7, atol=1e-7)


def is_png(path):
    return Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def one_line_error(err, code, got):
    assert got == code, err
    assert len(err.strip().splitlines()) == 1, err
    assert MESSAGE.match(err), err


DOUBLE_INTEGRATOR = {
    "A": [[1.0, 1.0], [0.0, 1.0]], "B": [[0.5], [1.0]],
    "X": {"box": {"lower": [-5.0, -2.0], "upper": [5.0, 2.0]}},
    "U": {"box": {"lower": [-1.0], "upper": [1.0]}},
    "target": {"box": {"lower": [-0.5, -0.5], "upper": [0.5, 0.5]}},
}


# ------------------------------------------------------------------------ nstep

def test_nstep_example_end_to_end_equals_the_library(capsys, work):
    code, out, err = run(capsys, "nstep", "nstep.json", "--progress")
    assert code == 0, err
    for name in ("nstep_set.json", "nstep_set.png", "nstep_report.json"):
        assert f"wrote {name}" in out
    assert is_png(work / "nstep_set.png")
    assert "lifted inequalities" in out and "ProjectedPolytope" in out
    K = rs.load(work / "nstep_set.json")
    assert isinstance(K, rs.ProjectedPolytope)
    pb = load_problem(work / "nstep.json")
    v = pb.values
    ref = rs.n_step_controllable_set(v["A"], v["B"], v["X"], v["U"], v["target"], v["N"],
                                     v["W"], **pb.options)
    assert isinstance(ref, rs.ProjectedPolytope)
    assert K.dim == ref.dim == 6 and K.lifted_dim == ref.lifted_dim
    assert_same_support(K, ref, 6)
    # K_N lies in X: by support functions on X's rows
    A, b = v["X"].A, v["X"].b
    assert np.all(np.asarray(K.support(A)) <= b + TOL)
    rep = json.loads((work / "nstep_report.json").read_text())
    assert rep["command"] == "nstep" and rep["set"]["set type"] == "ProjectedPolytope"
    assert rep["set"]["lifted dimension"] == K.lifted_dim
    assert rep["diagnostics"]["status"] == "lifted"
    assert rep["time [s]"] > 0 and rep["options"] == pb.options


def test_nstep_implicit_equals_the_explicit_projection(capsys, work):
    """Planar plant: the implicit set written by the command equals the explicit
    projection the library forms (vertex enumeration of the lifted set) — support
    functions, and membership of sampled points both ways."""
    W = {"box": {"lower": [-0.05, -0.05], "upper": [0.05, 0.05]}}
    data = {"problem": "nstep", **DOUBLE_INTEGRATOR, "N": 4, "W": W,
            "options": {"method": "lifted", "representation": "implicit"}}
    write(work / "di.json", data)
    code, _, err = run(capsys, "nstep", "di.json")
    assert code == 0, err
    K = rs.load(work / "di_set.json")
    assert isinstance(K, rs.ProjectedPolytope)
    pb = load_problem(work / "di.json")
    v = pb.values
    E = rs.n_step_controllable_set(v["A"], v["B"], v["X"], v["U"], v["target"], 4, v["W"],
                                   method="lifted", representation="polytope",
                                   projection="vertex")
    assert isinstance(E, rs.Polytope)
    assert_same_support(K, E, 2, k=60)
    pts = np.random.default_rng(1).uniform(*E.bounding_box(), size=(200, 2))
    inside = E.contains(pts)
    np.testing.assert_array_equal(K.contains(pts), inside)


def test_nstep_explicit_default_writes_a_polytope(capsys, work):
    data = {"problem": "nstep", **DOUBLE_INTEGRATOR, "N": 2}
    write(work / "p.json", data)
    code, out, err = run(capsys, "nstep", "p.json")
    assert code == 0, err
    P = rs.load(work / "p_set.json")
    assert isinstance(P, rs.Polytope)
    pb = load_problem(work / "p.json")
    v = pb.values
    ref = rs.n_step_controllable_set(v["A"], v["B"], v["X"], v["U"], v["target"], 2)
    assert P.equals(ref)
    assert "vertices" in out and "inequalities" in out


def test_nstep_with_a_zonotope_disturbance(capsys, work):
    Z = rs.Zonotope([0.0, 0.0], [[0.05, 0.02], [0.0, 0.04]])
    write(work / "Wz.json", Z.to_dict())
    data = {"problem": "nstep", **DOUBLE_INTEGRATOR, "N": 3, "W": {"file": "Wz.json"},
            "options": {"method": "lifted", "representation": "implicit"}}
    write(work / "z.json", data)
    code, _, err = run(capsys, "nstep", "z.json")
    assert code == 0, err
    K = rs.load(work / "z_set.json")
    pb = load_problem(work / "z.json")
    assert isinstance(pb.values["W"], rs.Zonotope)
    v = pb.values
    ref = rs.n_step_controllable_set(v["A"], v["B"], v["X"], v["U"], v["target"], 3, Z,
                                     method="lifted", representation="implicit")
    assert_same_support(K, ref, 2)


@pytest.mark.parametrize("change, field", [
    ({"target": None}, "target"),
    ({"B": [[0.5, 1.0]]}, "B"),
    ({"U": {"box": {"lower": [-1, -1], "upper": [1, 1]}}}, "U"),
    ({"N": 0}, "N"),
    ({"options": {"horizon": 3}}, "options.horizon"),
    ({"options": {"representation": "lazy"}}, "options.representation"),
    ({"options": {"method": "closed"}}, "options.method"),
    ({"options": {"projection": "magic"}}, "options.projection"),
    ({"options": {"representation": "implicit"}}, "options.representation"),
    ({"X": {"zonotope": {"center": [0, 0], "generators": [[1, 0], [0, 1]]}}}, "X"),
    ({"W": {"zonotope": {"center": [0, 0], "generators": [[1, 0]]}}},
     "W.zonotope.generators"),
])
def test_nstep_bad_files_name_the_field(capsys, work, change, field):
    data = {"problem": "nstep", **DOUBLE_INTEGRATOR, "N": 2,
            "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}}}
    apply_change(data, change)
    write(work / "bad.json", data)
    code, out, err = run(capsys, "nstep", "bad.json")
    one_line_error(err, 2, code)
    assert f"bad.json: field '{field}'" in err
    assert not (work / "bad_set.json").exists()


def test_nstep_empty_result_fails_with_code_1(capsys, work):
    data = {"problem": "nstep", **DOUBLE_INTEGRATOR, "N": 3,
            "target": {"box": {"lower": [-0.05, -0.05], "upper": [0.05, 0.05]}},
            "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}},
            "options": {"method": "lifted", "representation": "implicit"}}
    write(work / "e.json", data)
    code, _, err = run(capsys, "nstep", "e.json")
    one_line_error(err, 1, code)
    assert "empty" in err and "target" in err
    assert not (work / "e_set.json").exists()


# ------------------------------------------------------------------------ template

def rpi_violation(S, A, W):
    """max_i h_S(A^T t_i) + h_W(t_i) - c_i over the rows of S (<= 0 iff A S + W in S)."""
    H, h = S.hrep(minimal=False)[:2]
    return float(np.max(np.asarray(S.support(H @ A)) + np.asarray(W.support(H)) - h))


def test_template_example_end_to_end_equals_the_library(capsys, work):
    code, out, err = run(capsys, "template", "template.json")
    assert code == 0, err
    for name in ("template_set.json", "template_set.png", "template_report.json"):
        assert (work / name).exists()
    assert "verified" in out and "template directions" in out
    assert re.search(r"independent RPI check +passed", out)
    S = rs.load(work / "template_set.json")
    assert isinstance(S, rs.Polytope)
    pb = load_problem(work / "template.json")
    A, W = pb.values["A"], pb.values["W"]
    ref = rs.rpi_template(A, W)
    assert_same_support(S, ref, 6)
    assert rpi_violation(S, A, W) <= TOL                   # A S ⊕ W ⊆ S
    assert np.all(np.asarray(W.support(S.A)) <= S.b + TOL)  # W ⊆ S
    # the mRPI set lies in every RPI set: its inner approximation F_s too
    Fin = rs.mrpi(A, rs.Zonotope.from_polytope(W), 1e-3, representation="zonotope",
                  return_diagnostics=True)[1].inner
    assert np.all(np.asarray(Fin.support(S.A)) <= S.b + TOL)
    rep = json.loads((work / "template_report.json").read_text())
    assert rep["diagnostics"]["verified"] is True
    assert rep["set"]["inequalities"] == S.A.shape[0]


def test_template_with_given_directions_and_a_zonotope(capsys, work):
    T = np.vstack([np.eye(2), -np.eye(2), [[1, 1], [-1, -1], [1, -1], [-1, 1]]])
    data = {"problem": "template", "A": [[0.6, 0.3], [-0.2, 0.5]],
            "W": {"zonotope": {"center": [0.0, 0.0], "generators": [[0.1, 0.05], [0.0, 0.1]]}},
            "template": T.tolist()}
    write(work / "t.json", data)
    code, out, err = run(capsys, "template", "t.json")
    assert code == 0, err
    assert "given in the file" in out
    S = rs.load(work / "t_set.json")
    W = rs.Zonotope([0.0, 0.0], [[0.1, 0.05], [0.0, 0.1]])
    ref = rs.rpi_template(np.array(data["A"]), W, template=T)
    assert S.equals(ref)
    assert rpi_violation(S, np.array(data["A"]), W) <= TOL


def test_template_unbounded_set_is_written_without_a_picture(capsys, work):
    data = {"problem": "template", "A": [[0.5, 0.0], [0.0, 0.5]],
            "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}},
            "template": [[1.0, 0.0], [0.0, 1.0]]}
    write(work / "u.json", data)
    code, out, err = run(capsys, "template", "u.json")
    assert code == 0, err
    assert "no picture: the set is unbounded" in out
    assert (work / "u_set.json").exists() and not (work / "u_set.png").exists()
    assert json.loads((work / "u_report.json").read_text())["png"] is None


@pytest.mark.parametrize("change, field", [
    ({"W": None}, "W"),
    ({"A": [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]}, "A"),
    ({"template": [[1.0, 0.0, 0.0]]}, "template"),
    ({"options": {"epsilon": 0.1}}, "options.epsilon"),
    ({"options": {"return_diagnostics": True}}, "options.return_diagnostics"),
])
def test_template_bad_files_name_the_field(capsys, work, change, field):
    data = {"problem": "template", "A": [[0.5, 0.0], [0.0, 0.5]],
            "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}}}
    apply_change(data, change)
    write(work / "bad.json", data)
    code, _, err = run(capsys, "template", "bad.json")
    one_line_error(err, 2, code)
    assert f"bad.json: field '{field}'" in err


def test_template_unstable_system_fails_with_code_1(capsys, work):
    data = {"problem": "template", "A": [[1.1, 0.0], [0.0, 0.5]],
            "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}}}
    write(work / "s.json", data)
    code, _, err = run(capsys, "template", "s.json")
    one_line_error(err, 1, code)
    assert "Schur" in err


# ------------------------------------------------------------------------ mrpi, zonotopes

def test_mrpi_with_a_zonotope_set_file_returns_a_zonotope(capsys, work):
    code, out, err = run(capsys, "mrpi", "mrpi_chain.json")
    assert code == 0, err
    assert "generators" in out and "zonotope" in out
    F = rs.load(work / "mrpi_chain_set.json")
    assert isinstance(F, rs.Zonotope)
    pb = load_problem(work / "mrpi_chain.json")
    A, W = pb.values["A"], pb.values["W"]
    assert isinstance(W, rs.Zonotope)
    ref = rs.mrpi(A, W, pb.values["epsilon"], **pb.options)
    assert_same_support(F, ref, 4)
    # necessary condition of A F ⊕ W ⊆ F, in many random directions
    D = directions(4, 200, seed=3)
    lhs = np.asarray(F.support(D @ A)) + np.asarray(W.support(D))
    assert np.all(lhs <= np.asarray(F.support(D)) + TOL)
    assert np.all(np.asarray(W.support(D)) <= np.asarray(F.support(D)) + TOL)   # W ⊆ F


def test_mrpi_options_representation_and_order_pass_through(capsys, work):
    A = [[0.4, 0.1, 0.0], [0.0, 0.3, 0.1], [0.1, 0.0, 0.35]]
    Z = {"zonotope": {"center": [0, 0, 0], "generators": [[0.1, 0.02, 0], [0, 0.1, 0],
                                                          [0, 0.01, 0.1]]}}
    data = {"problem": "mrpi", "A": A, "W": Z, "epsilon": 1e-3,
            "options": {"representation": "zonotope", "order": 2}}
    write(work / "o.json", data)
    code, out, err = run(capsys, "mrpi", "o.json")
    assert code == 0, err
    F = rs.load(work / "o_set.json")
    assert isinstance(F, rs.Zonotope) and F.num_generators <= 6
    pb = load_problem(work / "o.json")
    ref = rs.mrpi(pb.values["A"], pb.values["W"], 1e-3, representation="zonotope", order=2)
    assert_same_support(F, ref, 3)
    # the polytope route is asked for by the option, and gives a Polytope
    data["options"] = {"representation": "polytope"}
    write(work / "p.json", data)
    code, _, err = run(capsys, "mrpi", "p.json")
    assert code == 0, err
    assert isinstance(rs.load(work / "p_set.json"), rs.Polytope)


@pytest.mark.parametrize("options, field", [
    ({"representation": "ellipsoid"}, "options.representation"),
    ({"order": 0.5}, "options.order"),
    ({"order": "two"}, "options.order"),
])
def test_mrpi_bad_option_values_are_named(capsys, work, options, field):
    data = json.loads((work / "mrpi_chain.json").read_text())
    data["options"] = options
    write(work / "mrpi_chain.json", data)
    code, _, err = run(capsys, "mrpi", "mrpi_chain.json")
    one_line_error(err, 2, code)
    assert f"field '{field}'" in err


def test_mrpi_order_on_the_chain_gives_a_small_rpi_zonotope(capsys, work):
    """order passes through on the 4-state chain: a zonotope of at most 3 n generators,
    the library's, and invariant by support functions in many random directions."""
    data = json.loads((work / "mrpi_chain.json").read_text())
    data["options"] = {"representation": "zonotope", "order": 3}
    write(work / "mrpi_chain.json", data)
    code, out, err = run(capsys, "mrpi", "mrpi_chain.json")
    assert code == 0, err
    F = rs.load(work / "mrpi_chain_set.json")
    assert isinstance(F, rs.Zonotope) and F.num_generators <= 12
    pb = load_problem(work / "mrpi_chain.json")
    A, W = pb.values["A"], pb.values["W"]
    assert_same_support(F, rs.mrpi(A, W, 1e-3, representation="zonotope", order=3), 4)
    D = directions(4, 200, seed=6)
    lhs = np.asarray(F.support(D @ A)) + np.asarray(W.support(D))
    assert np.all(lhs <= np.asarray(F.support(D)) + TOL)


def test_mrpi_not_converged_fails_with_code_1(capsys, work):
    data = json.loads((work / "mrpi_chain.json").read_text())
    data["options"] = {"representation": "zonotope", "max_iter": 5}
    write(work / "mrpi_chain.json", data)
    code, _, err = run(capsys, "mrpi", "mrpi_chain.json")
    one_line_error(err, 1, code)
    assert "not converged" in err and "max_iter" in err
    assert not (work / "mrpi_chain_set.json").exists()


def test_a_zonotope_in_a_polytope_only_field_is_refused(capsys, work):
    data = json.loads((work / "maxrpi.json").read_text())
    data["X"] = {"file": "chain_W.json"}
    write(work / "maxrpi.json", data)
    code, _, err = run(capsys, "maxrpi", "maxrpi.json")
    assert code == 2
    assert "field 'X': is a Zonotope; this field takes a Polytope" in err


# ------------------------------------------------------------------------ plot

def test_plot_zonotope_and_projected_files(capsys, work):
    Z = rs.Zonotope([0.5, -0.2], [[0.3, 0.1, -0.2], [0.0, 0.2, 0.25]])
    write(work / "Z.json", Z.to_dict())
    code, out, err = run(capsys, "plot", "Z.json", "--out", "Z.png")
    assert code == 0, err and is_png(work / "Z.png")
    assert run(capsys, "nstep", "nstep.json")[0] == 0
    code, _, err = run(capsys, "plot", "nstep_set.json")
    one_line_error(err, 2, code)
    assert "--project" in err
    code, out, err = run(capsys, "plot", "nstep_set.json", "--project", "1,4", "--out",
                         "K14.png")
    assert code == 0, err
    assert is_png(work / "K14.png")
    code, _, err = run(capsys, "plot", "nstep_set.json", "--project", "1,7", "--out", "x.png")
    one_line_error(err, 2, code)
    assert "x7 does not exist" in err


def test_plot_of_sets_of_different_dimension_with_common_coordinates(capsys, work):
    write(work / "A.json", rs.Polytope.box([0, 0], [1, 1]).to_dict())
    write(work / "B.json", rs.Zonotope.from_box([0, 0, 0], [2, 2, 2]).to_dict())
    code, _, err = run(capsys, "plot", "A.json", "B.json", "--project", "1,2", "--out",
                       "ab.png")
    assert code == 0, err


def test_projected_plot_stays_implicit_until_the_two_d_shadow(work, monkeypatch):
    """--project on a ProjectedPolytope keeps coordinates of the lifted set: the explicit
    projection is formed once, in 2-D, and the drawn polygon has the support function
    of the 6-D set in the plane of x1, x4 (one LP over the lifted rows per direction)."""
    K, _ = rs.n_step_controllable_set(
        *(load_problem(work / "nstep.json").values[k] for k in ("A", "B", "X", "U",
                                                                 "target", "N", "W")),
        method="lifted", representation="implicit", return_diagnostics=True)
    calls = []
    real = rs.ProjectedPolytope.to_polytope

    def spy(self, method="auto"):
        calls.append(self.dim)
        return real(self, method)

    monkeypatch.setattr(rs.ProjectedPolytope, "to_polytope", spy)
    P2 = cli._projected(K, [0, 3], "K")
    assert calls == [2] and isinstance(P2, rs.Polytope) and P2.dim == 2
    D2 = directions(2, 30, seed=5)
    D6 = np.zeros((30, 6))
    D6[:, [0, 3]] = D2
    np.testing.assert_allclose(np.asarray(P2.support(D2)), np.asarray(K.support(D6)),
                               rtol=1e-6, atol=1e-7)


def test_drawn_zonotope_has_the_zonotope_support():
    rng = np.random.default_rng(2)
    Z = rs.Zonotope(rng.standard_normal(4), rng.standard_normal((4, 30)))
    P = _cli_draw.drawable(_cli_draw.keep_coordinates(Z, [1, 3]))
    D2 = directions(2, 50, seed=4)
    D4 = np.zeros((50, 4))
    D4[:, [1, 3]] = D2
    np.testing.assert_allclose(np.asarray(P.support(D2)), np.asarray(Z.support(D4)),
                               rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------------ conventions

def test_help_lists_the_new_commands_with_examples(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    assert "robustsets nstep docs/examples/nstep.json" in out
    assert "robustsets template docs/examples/template.json" in out
    for command in ("nstep", "template"):
        code, out, _ = run(capsys, command, "--help")
        assert code == 0 and f"robustsets {command} docs/examples/{command}.json" in out


def test_new_commands_refuse_to_overwrite_and_honour_out(capsys, work):
    assert run(capsys, "template", "template.json", "--out", "res/S")[0] == 0
    for name in ("S.json", "S.png", "S_report.json"):
        assert (work / "res" / name).exists()
    before = (work / "res" / "S.json").read_text()
    code, _, err = run(capsys, "template", "template.json", "--out", "res/S")
    assert code == 2
    assert err.startswith("robustsets template: error: res/S.json, res/S.png, "
                          "res/S_report.json already exist; pass --force")
    assert (work / "res" / "S.json").read_text() == before
    (work / "nstep_report.json").write_text("keep")
    code, _, err = run(capsys, "nstep", "nstep.json")
    assert code == 2 and "nstep_report.json already exists" in err
    assert (work / "nstep_report.json").read_text() == "keep"
    assert run(capsys, "template", "template.json", "--out", "res/S", "--force")[0] == 0


def test_wrong_command_for_a_new_kind(capsys, work):
    code, _, err = run(capsys, "template", "nstep.json")
    one_line_error(err, 2, code)
    assert "run 'robustsets nstep nstep.json'" in err


def test_three_d_pictures_have_the_limits_of_the_drawn_sets():
    """Polytopes whose facets have different vertex counts (an mRPI set with hundreds of
    facets): matplotlib's autoscale reads uninitialised padding of the face array, so the
    limits are set from the vertices; repeated drawings stay finite and tight."""
    import io

    A = np.array([[0.4, 0.1, 0.0], [0.0, 0.3, 0.1], [0.1, 0.0, 0.35]])
    F = rs.mrpi(A, rs.Polytope.box([-0.1] * 3, [0.1] * 3), 1e-3, representation="polytope")
    assert isinstance(F, rs.Polytope) and F.A.shape[0] > 100
    lo, hi = F.bounding_box()
    for _ in range(6):
        fig, ax = _cli_draw.new_figure(3)
        _cli_draw.plot_sets(ax, [(F, "F", {})], 3)
        for k, lim in enumerate((ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
            width = hi[k] - lo[k]
            assert lo[k] - 0.2 * width <= lim[0] <= lo[k]
            assert hi[k] <= lim[1] <= hi[k] + 0.2 * width
        _cli_draw.save_figure(fig, io.BytesIO(), 100)


def test_projected_plots_label_the_kept_coordinates(capsys, work, monkeypatch):
    axes = []
    real = cli._new_figure

    def spy(ndim):
        fig, ax = real(ndim)
        axes.append(ax)
        return fig, ax

    monkeypatch.setattr(cli, "_new_figure", spy)
    assert run(capsys, "nstep", "nstep.json")[0] == 0
    assert (axes[-1].get_xlabel(), axes[-1].get_ylabel()) == ("x1", "x2")
    assert run(capsys, "plot", "nstep_set.json", "--project", "1,4", "--out", "k.png")[0] == 0
    assert (axes[-1].get_xlabel(), axes[-1].get_ylabel()) == ("x1", "x4")


def test_maxrpi_with_a_zonotope_disturbance_equals_the_polytope_route(capsys, work):
    """The same box W as a Zonotope and as a Polytope gives the same maximal RPI set."""
    data = json.loads((work / "maxrpi.json").read_text())
    assert run(capsys, "maxrpi", "maxrpi.json")[0] == 0
    data["W"] = {"zonotope": {"center": [0.0, 0.0], "generators": [[0.1, 0.0], [0.0, 0.1]]}}
    write(work / "mz.json", data)
    code, _, err = run(capsys, "maxrpi", "mz.json")
    assert code == 0, err
    assert rs.load(work / "mz_set.json").equals(rs.load(work / "maxrpi_set.json"))
