"""Heat-method geodesics against exact answers, and the two RBF forms."""
import warnings

import numpy as np
import potpourri3d as pp3d
import pytest

from semkp.errors import SemkpError
from semkp.geodesic import UnreachableWarning, geodesic_distances, rbf
from tests.conftest import sphere_points


def test_sphere_great_circle_distance_within_3_percent():
    p = sphere_points(4000)
    src = np.array([0, 1, 2])
    d = geodesic_distances(p, src)
    exact = np.arccos(np.clip(p @ p[src].T, -1, 1))
    away = exact > 0.2  # the heat method smooths the distance at the source
    rel = np.abs(d - exact)[away] / exact[away]
    assert rel.mean() < 0.03


def test_plane_euclidean_distance_within_3_percent():
    g = np.linspace(0, 1, 70)
    x, y = np.meshgrid(g, g)
    p = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    p += np.random.default_rng(0).normal(scale=1e-4, size=p.shape)
    src = np.array([35 * 70 + 35])
    d = geodesic_distances(p, src)[:, 0]
    exact = np.linalg.norm(p - p[src], axis=1)
    away = exact > 0.1
    assert (np.abs(d - exact)[away] / exact[away]).mean() < 0.03


def test_equals_potpourri3d_on_the_same_points():
    p = sphere_points(2000, seed=3)
    src = np.array([5, 500])
    ours = geodesic_distances(p, src)
    solver = pp3d.PointCloudHeatSolver(p)
    theirs = np.stack([solver.compute_distance(5), solver.compute_distance(500)], 1)
    np.testing.assert_array_equal(ours, theirs)


def test_repeated_points_get_the_distance_of_their_twin():
    p = sphere_points(2000)
    q = np.concatenate([p, p[:50]])
    d = geodesic_distances(q, [0])
    np.testing.assert_array_equal(d[2000:], d[:50])
    exact = np.arccos(np.clip(q @ q[0], -1, 1))[:, None]
    away = exact > 0.2
    assert (np.abs(d - exact)[away] / exact[away]).mean() < 0.03


def test_disconnected_piece_gets_finite_column_max_and_a_warning():
    p = sphere_points(1500)
    q = np.concatenate([p, p + 10.0])
    with pytest.warns(UnreachableWarning, match="1500 of 3000 points unreachable"):
        d = geodesic_distances(q, [0, 1])
    assert np.isfinite(d).all()
    np.testing.assert_allclose(d[1500:], np.broadcast_to(d[:1500].max(0), (1500, 2)))


@pytest.mark.parametrize("pts, msg", [
    (np.zeros((3, 3)), "distinct points"),
    (np.stack([np.linspace(0, 1, 50)] * 3, 1), "collinear"),
    (np.full((10, 3), np.nan), "NaN or inf"),
])
def test_degenerate_clouds_are_refused(pts, msg):
    with pytest.raises(SemkpError, match=msg):
        geodesic_distances(pts, [0])


def test_rbf_forms_by_hand():
    d = np.array([[0.0, 0.0], [0.1, 0.5], [0.2, 1.0]])
    ref = rbf(d, "reference", 10.0)
    np.testing.assert_allclose(ref[:, 0], np.exp(-np.square(10 * np.array([0, 0.5, 1.0]))))
    np.testing.assert_allclose(ref[:, 1], np.exp(-np.square(10 * np.array([0, 0.5, 1.0]))))
    pap = rbf(d, "paper", 10.0)
    np.testing.assert_allclose(pap, np.exp(-10 * d ** 2))
    assert rbf(np.zeros((4, 1)), "reference")[:, 0].tolist() == [1, 1, 1, 1]
    with pytest.raises(SemkpError, match="target form 'gauss' unknown"):
        rbf(d, "gauss")
