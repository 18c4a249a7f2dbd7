"""to_dict / from_dict and JSON files: exact round trips, named errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

import robustsets as rs
from robustsets import io
from robustsets.errors import FileFormatError
from robustsets.generators import from_generators

P_ = rs.Polytope


def _cases():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((9, 3)) / 3.0  # non-terminating binary fractions
    V = P_.from_vrep(X)
    H = P_.from_hrep(rng.standard_normal((8, 2)), rng.random(8) + 0.1)
    conv = P_.from_vrep(X)
    conv.A  # noqa: B018 - canonical form computed
    return {
        "vrep": V,
        "hrep": H,
        "canonical": conv,
        "equalities": P_.from_hrep([[1.0, 0.0], [-1.0, 0.0]], [1 / 3, 1 / 7],
                                   Aeq=[[0.1, 0.7]], beq=[np.pi]),
        "unbounded": from_generators([[0.1, 0.2]], [[1.0, 0.3]]),
        "empty": P_.empty(4),
        "point": P_.point([1e-300, 1e300, -0.1]),
    }


@pytest.mark.parametrize("name", list(_cases()))
def test_dict_and_file_round_trip(tmp_path, name):
    P = _cases()[name]
    d = P.to_dict()
    assert d["schema_version"] == io.SCHEMA_VERSION
    json.dumps(d)  # JSON-ready
    Q = P_.from_dict(d)
    assert Q.dim == P.dim
    assert Q.is_empty == P.is_empty
    if not P.is_empty:
        assert Q.equals(P)
    path = tmp_path / f"{name}.json"
    io.save(P, path)
    R = io.load(path)
    saved = json.loads(path.read_text())
    back = R.to_dict()
    # exact floats: the stored arrays are bit-identical after the file round trip
    for rep in ("hrep", "vrep"):
        if rep in back:
            for key, val in back[rep].items():
                assert np.array_equal(np.array(val), np.array(saved[rep][key])), (rep, key)
    if not P.is_empty:
        assert R.equals(P)
    if P._hraw is not None:
        assert all(np.array_equal(x, y) for x, y in zip(P.hrep(minimal=False),
                                                           R.hrep(minimal=False), strict=True))


def test_vertex_data_exact():
    X = np.array([[0.1, 0.2], [1 / 3, 2 / 3], [np.e, -np.pi]])
    P = P_.from_vrep(X)
    Q = P_.from_dict(json.loads(json.dumps(P.to_dict())))
    assert np.array_equal(np.array(Q.to_dict()["vrep"]["points"]), X)


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d.pop("dim"), "dim"),
    (lambda d: d.update(dim="three"), "dim"),
    (lambda d: d.update(schema_version=99), "schema_version"),
    (lambda d: d.update(type="Ellipsoid"), "type"),
    (lambda d: d["hrep"].update(b=[1.0]), "hrep.b"),
    (lambda d: d["hrep"].update(A=[[1.0, 2.0, 3.0]]), "hrep.A"),
    (lambda d: d["hrep"].update(A="abc"), "hrep.A"),
    (lambda d: d["hrep"].pop("A"), "'A'"),
    (lambda d: d["hrep"].update(b=[1.0, "x", 2.0, 3.0]), "hrep.b"),
    (lambda d: d.pop("hrep"), "hrep"),
    (lambda d: d.update(empty="no"), "empty"),
])
def test_malformed_dict_names_field(mutate, field):
    d = P_.box([0, 0], [1, 1]).to_dict()
    d.pop("vrep", None)
    mutate(d)
    with pytest.raises(FileFormatError, match=field.replace(".", r"\.")):
        P_.from_dict(d)


def test_malformed_file_names_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(FileFormatError, match="bad.json"):
        io.load(bad)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"type": "Polytope", "schema_version": 1, "dim": 2,
                                 "vrep": {"points": [[1, 2, 3]]}}))
    with pytest.raises(FileFormatError, match=r"wrong\.json.*vrep\.points"):
        io.load(wrong)
    with pytest.raises(FileFormatError, match="object"):
        P_.from_dict([1, 2])


def test_from_dict_reads_back_every_set_type(tmp_path):
    """The ConvexSet protocol's promise: io.from_dict(S.to_dict()) is S, for each type."""
    P = rs.Polytope.box([-1.0, -2.0], [1.0, 2.0])
    Z = rs.Zonotope([0.5, 0.0], [[1.0, 0.2, 0.0], [0.0, 0.3, 0.4]])
    S = rs.ProjectedPolytope(rs.Polytope.box([-1.0, -1.0, -3.0], [1.0, 1.0, 3.0]), [0, 2])
    d = np.random.default_rng(0).standard_normal((25, 2))
    for i, X in enumerate((P, Z, S)):
        back = io.from_dict(json.loads(json.dumps(X.to_dict())))
        assert type(back) is type(X)
        assert np.allclose(back.support(d), X.support(d), atol=1e-12)
        path = tmp_path / f"set{i}.json"
        path.write_text(json.dumps(X.to_dict()))
        assert type(rs.load(path)) is type(X)
    with pytest.raises(FileFormatError, match="type"):    # the classmethod reads Polytopes
        rs.Polytope.from_dict(Z.to_dict())
