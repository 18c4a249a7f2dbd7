"""Problem-file schema: the shipped examples load, every defect gets a one-line message
naming the file and the field, and set descriptions build the intended polytopes."""

from __future__ import annotations

import copy
import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustsets as rs
from cases.problems import (
    PROBLEM_KINDS,
    SCHEMA_VERSION,
    load_problem,
    load_set_file,
    parse_problem,
    parse_set,
    schema_markdown,
)
from robustsets.errors import FileFormatError

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"

MRPI = {
    "problem": "mrpi",
    "A": [[0.8, 0.5], [-0.4, 0.0]],
    "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}},
}


def _err(data, match, expect=None):
    with pytest.raises(FileFormatError, match=match) as info:
        parse_problem(data, Path("/somewhere/p.json"), expect=expect)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("p.json: ")
    return msg


@pytest.mark.parametrize("kind", sorted(PROBLEM_KINDS))
def test_every_kind_has_a_shipped_example_that_loads(kind):
    pb = load_problem(EXAMPLES / f"{kind}.json", expect=kind)
    assert pb.kind == kind
    assert pb.title
    for f in PROBLEM_KINDS[kind].fields:
        if f.required:
            assert pb.values[f.name] is not None


def test_values_have_the_declared_types_and_dimensions():
    pb = load_problem(EXAMPLES / "maxrpi.json")
    assert pb.dims == {"n": 2, "m": 1}
    assert pb.values["A"].shape == (2, 2) and pb.values["A"].dtype == float
    assert isinstance(pb.values["X"], rs.Polytope) and pb.values["X"].dim == 2
    assert pb.values["U"].dim == 1
    np.testing.assert_allclose(pb.values["X"].bounding_box()[1], [5.0, 2.0])


def test_defaults_fill_optional_numbers():
    pb = parse_problem(MRPI, "x.json")
    assert pb.values["epsilon"] == PROBLEM_KINDS["mrpi"].fields[2].default
    assert pb.options == {} and pb.title == "" and pb.plot_dims is None


def test_box_hrep_vrep_forms_describe_the_same_square():
    box = parse_set({"box": {"lower": [-1, -1], "upper": [1, 1]}})
    h = parse_set({"hrep": {"A": [[1, 0], [-1, 0], [0, 1], [0, -1]], "b": [1, 1, 1, 1]}})
    v = parse_set({"vrep": [[-1, -1], [1, -1], [1, 1], [-1, 1], [0, 0]]})
    assert box.equals(h) and h.equals(v)
    assert v.volume() == pytest.approx(4.0)


def test_hrep_with_equalities_is_lower_dimensional():
    seg = parse_set({"hrep": {"A": [[1, 0], [-1, 0]], "b": [1, 1], "Aeq": [[0, 1]],
                              "beq": [0.5]}})
    assert seg.affine_dim == 1
    assert seg.contains([0.3, 0.5]) and not seg.contains([0.3, 0.4])


def test_scalar_is_a_one_by_one_matrix_and_a_length_one_vector():
    pb = parse_problem({"problem": "mrpi", "A": 0.5, "W": {"box": {"lower": -1, "upper": 1}}})
    assert pb.values["A"].shape == (1, 1) and pb.values["W"].dim == 1


# ---------------------------------------------------------------- malformed top level

def test_not_an_object():
    _err([1, 2], "expected a JSON object at the top level, got a list")


def test_missing_problem_field():
    d = dict(MRPI)
    del d["problem"]
    _err(d, r"field 'problem': missing")


def test_unknown_problem_kind():
    _err({**MRPI, "problem": "mpc"}, r"field 'problem': unknown problem 'mpc'")


def test_kind_must_match_the_command():
    msg = _err(MRPI, r"field 'problem': this file describes a 'mrpi' problem", expect="roa")
    assert "robustsets mrpi /somewhere/p.json" in msg


def test_wrong_command_suggests_the_path_given(tmp_path):
    """The suggested command runs as typed: it names the file by the path the user gave
    (quoted for the shell when needed), not by its bare name."""
    sub = tmp_path / "my problems"
    sub.mkdir()
    f = sub / "F.json"
    f.write_text(json.dumps(MRPI))
    with pytest.raises(FileFormatError) as info:
        load_problem(f, expect="maxrpi")
    msg = str(info.value)
    assert msg.startswith("F.json: field 'problem'")
    assert f"'robustsets mrpi {shlex.quote(str(f))}'" in msg


def test_newer_schema_version_is_refused():
    _err({**MRPI, "version": SCHEMA_VERSION + 1}, r"field 'version': schema version")


def test_unknown_field_is_named():
    _err({**MRPI, "Wx": 1}, r"field 'Wx': unknown field for a 'mrpi' problem")


def test_missing_required_field():
    d = dict(MRPI)
    del d["W"]
    _err(d, r"field 'W': missing")


def test_options_must_be_an_object():
    _err({**MRPI, "options": [1]}, r"field 'options': expected an object")


# ---------------------------------------------------------------- malformed fields

def test_wrong_shape_names_the_field_and_the_source_of_the_dimension():
    d = {**MRPI, "W": {"box": {"lower": [-1, -1, -1], "upper": [1, 1, 1]}}}
    msg = _err(d, r"field 'W': set has dimension 3, expected n = 2 \(from 'A'\)")
    assert "p.json" in msg


def test_non_square_matrix():
    _err({**MRPI, "A": [[1, 0, 0], [0, 1, 0]]}, r"field 'A': has 3 columns")


def test_ragged_matrix():
    _err({**MRPI, "A": [[1, 0], [0]]}, r"field 'A': rows have different lengths")


def test_nan_in_a_matrix():
    _err({**MRPI, "A": [[float("nan"), 0], [0, 0.5]]}, r"field 'A': contains NaN")


def test_nan_literal_in_the_file_is_reported_by_field(tmp_path):
    f = tmp_path / "nan.json"
    f.write_text(json.dumps(MRPI).replace("0.8", "NaN"))
    with pytest.raises(FileFormatError, match=r"nan.json: field 'A': contains NaN"):
        load_problem(f)


def test_infinity_in_a_set_bound():
    d = copy.deepcopy(MRPI)
    d["W"]["box"]["upper"][1] = float("inf")
    _err(d, r"field 'W.box.upper': contains an infinite value")


def test_string_entry():
    _err({**MRPI, "A": [[1, "x"], [0, 1]]}, r"field 'A': entries must be numbers, found the "
                                           r"string 'x'")


def test_boolean_is_not_a_number():
    _err({**MRPI, "epsilon": True}, r"field 'epsilon': expected a number, got the boolean")


def test_negative_epsilon():
    _err({**MRPI, "epsilon": -1}, r"field 'epsilon': must be positive")


def test_integer_field():
    pb = load_problem(EXAMPLES / "roa.json")
    data = json.loads((EXAMPLES / "roa.json").read_text())
    assert pb.values["N"] == data["N"]
    _err({**data, "N": 2.5}, r"field 'N': expected an integer")
    _err({**data, "N": 0}, r"field 'N': must be at least 1")


def test_box_with_lower_above_upper():
    _err({**MRPI, "W": {"box": {"lower": [0, 1], "upper": [1, 0]}}},
         r"field 'W.box': lower\[1\] = 1 exceeds upper\[1\] = 0")


def test_box_missing_key():
    _err({**MRPI, "W": {"box": {"lower": [0, 1]}}}, r"field 'W.box.upper': missing")


def test_set_with_two_forms():
    _err({**MRPI, "W": {"box": {"lower": [0, 0], "upper": [1, 1]}, "vrep": [[0, 0]]}},
         r"field 'W': a set has exactly one key")


def test_set_that_is_not_an_object():
    _err({**MRPI, "W": [[0, 0]]}, r"field 'W': expected a set object")


def test_hrep_rows_and_b_disagree():
    _err({**MRPI, "W": {"hrep": {"A": [[1, 0], [0, 1]], "b": [1]}}},
         r"field 'W.hrep.b': has length 1 but A has 2 rows")


def test_unrecognised_set_dictionary_is_named():
    msg = _err({**MRPI, "W": {"circle": 1}}, r"field 'W': ")
    assert "box" in msg


def test_cross_field_rules():
    data = json.loads((EXAMPLES / "maxrpi.json").read_text())
    d = dict(data)
    del d["B"]
    _err(d, r"field 'B': 'B' and 'K' go together")
    d = dict(data)
    del d["B"], d["K"]
    _err(d, r"field 'U': input constraints need the gain")
    roa = json.loads((EXAMPLES / "roa.json").read_text())
    d = dict(roa)
    del d["U"]
    _err(d, r"field 'U': missing: give 'Omega'")
    d = {**roa, "Omega": {"box": {"lower": [-1, -5, -2], "upper": [1, 5, 2]}}}
    _err(d, r"field 'Omega': give either 'Omega' or 'X' and 'U'")


def test_omega_dimension_is_m_plus_n():
    roa = json.loads((EXAMPLES / "roa.json").read_text())
    d = {k: v for k, v in roa.items() if k not in ("X", "U")}
    d["Omega"] = {"box": {"lower": [-1, -5, -2], "upper": [1, 5, 2]}}
    assert parse_problem(d).values["Omega"].dim == 3
    d["Omega"] = {"box": {"lower": [-1, -5], "upper": [1, 5]}}
    _err(d, r"field 'Omega': set has dimension 2, expected m\+n \(m = 1 \+ n = 2\)")


def test_mria_rate_bound_needs_matching_dimensions():
    data = json.loads((EXAMPLES / "mria.json").read_text())
    d = {**data, "V": {"box": {"lower": [-1, -1], "upper": [1, 1]}}}
    _err(d, r"field 'V': set has dimension 2 but W has dimension 1")


def test_plot_dims_validation():
    """plot_dims numbers coordinates as the axes are labelled: 1 is x1."""
    assert parse_problem({**MRPI, "plot_dims": [2, 1]}).plot_dims == [2, 1]
    _err({**MRPI, "plot_dims": [1, 1]}, r"field 'plot_dims': coordinate numbers must be "
                                        r"distinct")
    _err({**MRPI, "plot_dims": [0, 1]}, r"field 'plot_dims': .*at least 1 \(1 for x1\)")
    _err({**MRPI, "plot_dims": [1, 2, 3, 4]}, r"field 'plot_dims': expected a list of 1 to 3")


# ---------------------------------------------------------------- files

def test_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match=r"nope.json: no such file"):
        load_problem(tmp_path / "nope.json")


def test_not_json(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text('{"problem": "mrpi",\n "A": [[1, 2]\n}')
    with pytest.raises(FileFormatError, match=r"bad.json: not valid JSON \(line 3, column 1"):
        load_problem(f)


def test_binary_file(tmp_path):
    f = tmp_path / "bin.json"
    f.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(FileFormatError, match=r"bin.json: not a text file"):
        load_problem(f)


def test_set_given_by_file_is_read_relative_to_the_problem(tmp_path):
    (tmp_path / "sets").mkdir()
    (tmp_path / "sets" / "W.json").write_text(
        json.dumps({"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}}))
    f = tmp_path / "p.json"
    f.write_text(json.dumps({**MRPI, "W": {"file": "sets/W.json"}}))
    pb = load_problem(f)
    assert pb.values["W"].equals(rs.Polytope.box([-0.1, -0.1], [0.1, 0.1]))


def test_set_file_missing_is_reported(tmp_path):
    f = tmp_path / "p.json"
    f.write_text(json.dumps({**MRPI, "W": {"file": "W.json"}}))
    with pytest.raises(FileFormatError, match=r"W.json: no such file"):
        load_problem(f)


def test_set_file_round_trip_through_to_dict(tmp_path):
    P = rs.Polytope.from_vrep([[0, 0], [2, 0], [0, 1]])
    f = tmp_path / "tri.json"
    f.write_text(json.dumps(P.to_dict()))
    (Q,) = load_set_file(f)
    assert Q.equals(P)
    g = tmp_path / "two.json"
    g.write_text(json.dumps([P.to_dict(), (2 * P).to_dict()]))
    sets = load_set_file(g)
    assert len(sets) == 2 and sets[1].volume() == pytest.approx(4 * P.volume())
    # and a to_dict set inside a problem file
    d = {**MRPI, "W": (0.1 * P - np.array([0.05, 0.03])).to_dict()}
    assert parse_problem(d).values["W"].equals(0.1 * P - np.array([0.05, 0.03]))


def test_schema_markdown_lists_every_field():
    md = schema_markdown()
    for kind in PROBLEM_KINDS.values():
        assert f"### `{kind.name}`" in md
        for f in kind.fields:
            assert f"| `{f.name}` |" in md


# ------------------------------------------------------------------------ zonotopes, new kinds

def test_inline_zonotope_form_builds_the_zonotope():
    G = [[0.1, 0.02, 0.0], [0.0, 0.05, 0.1]]
    pb = parse_problem({**MRPI, "W": {"zonotope": {"center": [0.01, 0.0], "generators": G}}})
    W = pb.values["W"]
    assert isinstance(W, rs.Zonotope)
    # support function against the closed form h(d) = d·c + sum_j |d·g_j|
    D = np.random.default_rng(0).standard_normal((20, 2))
    ref = D @ np.array([0.01, 0.0]) + np.abs(D @ np.array(G)).sum(axis=1)
    np.testing.assert_allclose(W.support(D), ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("zono, field", [
    ({"center": [0, 0]}, "W.zonotope.generators"),
    ({"generators": [[1], [0]]}, "W.zonotope.center"),
    ({"center": [0, 0], "generators": [[1, 0]]}, "W.zonotope.generators"),
    ({"center": [0, 0], "generators": [[1, float("nan")], [0, 1]]}, "W.zonotope.generators"),
    ({"center": [0, 0], "generators": [[1], [0]], "order": 2}, "W.zonotope.order"),
    ([1, 2], "W.zonotope"),
])
def test_malformed_zonotopes_name_the_field(zono, field):
    _err({**MRPI, "W": {"zonotope": zono}}, re.escape(f"field '{field}'"))


def test_zonotope_set_file_is_read_in_a_field_that_takes_one(tmp_path):
    Z = rs.Zonotope([0.0, 0.0], [[0.1, 0.05], [0.0, 0.1]])
    (tmp_path / "Z.json").write_text(json.dumps(Z.to_dict()))
    f = tmp_path / "p.json"
    f.write_text(json.dumps({**MRPI, "W": {"file": "Z.json"}}))
    W = load_problem(f).values["W"]
    assert isinstance(W, rs.Zonotope) and W.equals(Z)
    (Q,) = load_set_file(tmp_path / "Z.json")
    assert isinstance(Q, rs.Zonotope) and Q.equals(Z)
    # as an inline to_dict dictionary too
    assert parse_problem({**MRPI, "W": Z.to_dict()}).values["W"].equals(Z)


def test_fields_that_need_a_polytope_refuse_other_set_types(tmp_path):
    Z = {"zonotope": {"center": [0.0, 0.0], "generators": [[1.0, 0.0], [0.0, 1.0]]}}
    data = {"problem": "maxrpi", "A": [[0.5, 0.0], [0.0, 0.5]], "X": Z}
    msg = _err(data, r"field 'X': is a Zonotope; this field takes a Polytope")
    assert "box, hrep, vrep" in msg
    L = rs.Polytope.box([-1, -1, -1], [1, 1, 1])
    S = rs.ProjectedPolytope(L, [0, 1])
    _err({**MRPI, "W": S.to_dict()}, r"field 'W': is a ProjectedPolytope; this field takes "
                                    r"a Polytope or a Zonotope")


def test_projected_set_files_load(tmp_path):
    L = rs.Polytope.from_hrep([[1, 1, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1]], [1, 0, 0, 0])
    S = rs.ProjectedPolytope(L, [0, 2])
    (tmp_path / "S.json").write_text(json.dumps(S.to_dict()))
    (Q,) = load_set_file(tmp_path / "S.json")
    assert isinstance(Q, rs.ProjectedPolytope) and Q.keep == (0, 2)
    D = np.random.default_rng(1).standard_normal((10, 2))
    np.testing.assert_allclose(Q.support(D), S.support(D))


def test_new_kinds_bind_their_dimensions():
    nstep = load_problem(EXAMPLES / "nstep.json")
    assert nstep.dims == {"n": 6, "m": 3} and nstep.values["N"] == 20
    assert nstep.values["W"].dim == 6
    tpl = load_problem(EXAMPLES / "template.json")
    assert tpl.dims == {"n": 6} and tpl.values["template"] is None
    d = {"problem": "template", "A": [[0.5, 0], [0, 0.5]],
         "W": {"box": {"lower": [-1, -1], "upper": [1, 1]}}, "template": [[1, 0, 0]]}
    _err(d, r"field 'template': has 3 columns .*expected n = 2 \(from 'A'\)")
    chain = load_problem(EXAMPLES / "mrpi_chain.json")
    assert isinstance(chain.values["W"], rs.Zonotope) and chain.dims == {"n": 4}
    assert chain.options == {"representation": "zonotope"}


def test_schema_marks_the_fields_that_take_a_zonotope():
    md = schema_markdown()
    assert "| `W` | set | set in R^n (Polytope or Zonotope) |" in md
    assert "| `X` | set | set in R^n |" in md


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 4), p=st.integers(0, 6), seed=st.integers(0, 2**31 - 1))
def test_inline_zonotope_support_is_the_closed_form(n, p, seed):
    """Any center and generator matrix written in the file gives the zonotope whose
    support function is h(d) = d·c + Σ_j |d·g_j| (generators are the columns)."""
    rng = np.random.default_rng(seed)
    c, G = rng.standard_normal(n), rng.standard_normal((n, p))
    W = parse_set({"zonotope": {"center": c.tolist(), "generators": G.tolist()}}, where="W")
    assert isinstance(W, rs.Zonotope) and W.dim == n
    D = rng.standard_normal((8, n))
    np.testing.assert_allclose(W.support(D), D @ c + np.abs(D @ G).sum(axis=1),
                               rtol=1e-12, atol=1e-12)
