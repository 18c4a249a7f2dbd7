"""Plotting: artists for 1-D/2-D/3-D and lower-dimensional sets; no matplotlib on import."""

from __future__ import annotations

import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

import robustsets as rs
from robustsets.errors import InvalidInputError
from robustsets.plotting import plot, plot_sets

P_ = rs.Polytope


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def test_import_does_not_import_matplotlib():
    code = "import sys, robustsets; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_2d_polygon_segment_point():
    fig, ax = plt.subplots()
    arts = P_.box([0, 0], [1, 2]).plot(ax, facecolor="red", alpha=0.3, label="box")
    assert len(arts) == 1
    xy = arts[0].get_xy()
    assert {tuple(p) for p in np.round(xy, 9)} >= {(0, 0), (1, 0), (1, 2), (0, 2)}
    seg = plot(P_.from_vrep([[0, 0], [1, 1]]), ax, color="k")
    assert len(seg) == 1 and np.allclose(sorted(seg[0].get_xdata()), [0, 1])
    pt = plot(P_.point([0.5, 0.5]), ax)
    assert pt[0].get_marker() == "o"
    assert plot(P_.empty(2), ax) == []


def test_1d_and_3d():
    fig, ax = plt.subplots()
    arts = plot(P_.box([-1], [2]), ax)
    assert np.allclose(arts[0].get_xdata(), [-1, 2])
    fig = plt.figure()
    ax3 = fig.add_subplot(projection="3d")
    arts = plot(P_.box([0, 0, 0], [1, 1, 1]), ax3, facecolor="blue")
    flat = plot(P_.from_vrep([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), ax3)
    fig.canvas.draw()
    assert len(arts) == 1 and len(arts[0].get_paths()) == 6
    assert len(flat[0].get_paths()) == 1
    seg = plot(P_.from_vrep([[0, 0, 0], [1, 1, 1]]), ax3)
    assert len(seg) == 1


def test_unbounded_is_clipped():
    fig, ax = plt.subplots()
    quad = P_.from_hrep([[-1, 0], [0, -1]], [-1, -1])
    arts = plot(quad, ax, view=([0, 0], [5, 4]))
    xy = arts[0].get_xy()
    assert np.isclose(xy[:, 0].max(), 5) and np.isclose(xy[:, 1].max(), 4)
    assert np.isclose(xy[:, 0].min(), 1)
    assert len(plot(quad, ax)) == 1  # default view box


def test_plot_sets_and_errors():
    fig, ax = plt.subplots()
    sets = [P_.box([0, 0], [1, 1]), P_.box([2, 0], [3, 1]), P_.from_vrep([[0, 3], [3, 3]])]
    arts = plot_sets(sets, ax, labels=["a", "b", "c"], alpha=0.2)
    assert len(arts) == 3
    assert [a.get_label() for a in arts] == ["a", "b", "c"]
    with pytest.raises(InvalidInputError, match="dimension"):
        plot(P_.box(np.zeros(4), np.ones(4)), ax)


def test_color_sets_face_and_edge_without_a_warning():
    """``color=`` means face and edge, as in matplotlib, and never triggers matplotlib's
    'color overrides edgecolor/facecolor' UserWarning (2-D patch and 3-D collection)."""
    import warnings

    from matplotlib.colors import to_rgba

    fig, ax = plt.subplots()
    fig3 = plt.figure()
    ax3 = fig3.add_subplot(projection="3d")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (patch,) = P_.box([0, 0], [1, 1]).plot(ax, color="C2", alpha=0.4)
        (own_edge,) = P_.box([0, 0], [1, 1]).plot(ax, color="C2", edgecolor="k")
        (coll,) = P_.box([0, 0, 0], [1, 1, 1]).plot(ax3, color="C3")
        (seg,) = plot(P_.from_vrep([[0, 0], [1, 1]]), ax, color="C4", alpha=0.4)
        (dot,) = plot(P_.point([0.5, 0.5]), ax, edgecolor="C5")
        fig3.canvas.draw()
    c2 = to_rgba("C2", 0.4)
    assert np.allclose(patch.get_facecolor(), c2) and np.allclose(patch.get_edgecolor(), c2)
    assert np.allclose(own_edge.get_facecolor(), to_rgba("C2", 0.5))
    assert np.allclose(own_edge.get_edgecolor(), to_rgba("k", 0.5))
    assert np.allclose(coll.get_facecolor()[0][:3], to_rgba("C3")[:3])
    assert np.allclose(coll.get_edgecolor()[0][:3], to_rgba("C3")[:3])
    assert seg.get_color() == "C4" and dot.get_color() == "C5"


def test_default_edge_is_black_and_facecolor_only_keeps_it():
    fig, ax = plt.subplots()
    (patch,) = P_.box([0, 0], [1, 1]).plot(ax, facecolor="C1")
    from matplotlib.colors import to_rgba
    assert np.allclose(patch.get_edgecolor(), to_rgba("black", 0.5))
    assert np.allclose(patch.get_facecolor(), to_rgba("C1", 0.5))


def test_3d_limits_come_from_the_vertices():
    """Facets with different vertex counts (triangles and quadrilaterals): the 3-D limits
    are the vertex bounds, not an autoscale over the face array's padding."""
    rng = np.random.default_rng(4)
    P = P_.from_vrep(np.vstack([rng.standard_normal((40, 3)),
                                [[3, 3, 3], [3, 3, -3], [3, -3, 3], [3, -3, -3]]]))
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    plot(P, ax=ax)
    V = P.vertices
    for get, j in ((ax.get_xlim, 0), (ax.get_ylim, 1), (ax.get_zlim, 2)):
        lo, hi = get()
        assert np.isfinite([lo, hi]).all()
        span = V[:, j].max() - V[:, j].min()
        assert lo <= V[:, j].min() and hi >= V[:, j].max()
        assert hi - lo <= 1.5 * span
