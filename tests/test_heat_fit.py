"""semkp.shape.heat_fit: a keypoint read off the shape of its heat, on analytic clouds
(a sphere's cap with the heat an exact RBF of the straight distance), in a hole where no
mean of points can reach it, the fallbacks, bad knobs, and the shape decoder's use of it."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from semkp.errors import SemkpError
from semkp.shape.heat_fit import MIN_POINTS, SUPPORT_RADIUS, fit_keypoints, hole_mask, support_counts
from semkp.inference.keypoints import refined_keypoints
from semkp.shape import DecoderSettings, ShapeModel, decode_scan
from semkp.scan import CATTLE


def sphere_cap(n=6000, radius=0.5, seed=0):
    """(n, 3) points on the upper cap (z > 0.3 m) of a sphere of `radius` m at the origin."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(4 * n, 3))
    v = v / np.linalg.norm(v, axis=1, keepdims=True) * radius
    return v[v[:, 2] > 0.3][:n]


def tilted(xy):
    """(n, 2) plane coordinates (m) -> (n, 3) points on a plane tilted 30 deg about x
    and moved off the origin, so the fit's plane is not an axis one."""
    a = np.radians(30.0)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    return np.c_[xy, np.zeros(len(xy))] @ R.T + [0.7, -0.2, -0.4]


def rbf(points, key, scale, peak=1.0):
    """The reference target's form, peak * exp(-(d / scale)^2), of the straight distance."""
    return peak * np.exp(-(np.linalg.norm(points - key, axis=-1) / scale) ** 2)


def as_torch(*arrays):
    return [torch.tensor(np.asarray(a), dtype=torch.float64)[None] for a in arrays]


def on_sphere(x, radius=0.5):
    """x (..., 3) moved radially onto the sphere."""
    return x / np.linalg.norm(x, axis=-1, keepdims=True) * radius


KEY = np.array([0.12, -0.05, np.sqrt(0.25 - 0.12 ** 2 - 0.05 ** 2)])  # on the sphere
FLAT_KEY = tilted(np.array([[0.013, -0.021]]))[0]


def test_the_fit_finds_a_keypoint_between_points():
    """On a plane, no point within 4 mm of the keypoint; started 3 cm off, the fit lands
    on it to a few hundredths of a millimetre whatever the RBF's scale, or a peak short of 1."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.4, 0.4, (8000, 2))
    pts = tilted(xy)
    pts = pts[np.linalg.norm(pts - FLAT_KEY, axis=1) > 0.004]
    for scale, peak in ((0.15, 1.0), (0.25, 0.7)):
        heat = rbf(pts, FLAT_KEY, scale, peak)[:, None]
        h, p, x0 = as_torch(heat, pts, (FLAT_KEY + [0.03, 0.0, 0.0])[None])
        x = fit_keypoints(h, p, x0, radius=0.2)[0, 0].numpy()
        assert np.linalg.norm(x - FLAT_KEY) < 5e-5


def test_the_fit_reaches_into_a_hole_where_the_refined_mean_cannot():
    """A square grid (7 mm) with every point within 6 cm of the keypoint gone (its
    cameras missing), the hole centred on it: the refined mean stays on the hole's rim,
    the fit finds the keypoint from the points around it."""
    g = np.arange(-40, 41) * 0.007
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + [0.013, -0.021]
    pts = tilted(xy)
    pts = pts[np.linalg.norm(pts - FLAT_KEY, axis=1) > 0.06]
    heat = rbf(pts, FLAT_KEY, 0.2)[:, None]
    h, p = as_torch(heat, pts)
    refined = refined_keypoints(h, p, 0.03)
    assert np.linalg.norm(refined[0, 0].numpy() - FLAT_KEY) > 0.05
    # a radius that takes in the whole ring the heat reaches (the points down to 0.2 of
    # the rim's heat), so the ring is symmetric about the keypoint: see the module's
    # "what it cannot do"
    x = fit_keypoints(h, p, refined, radius=0.35)[0, 0].numpy()
    assert np.linalg.norm(x - FLAT_KEY) < 1e-4


def test_with_the_peak_free_the_fit_is_exact_in_a_hole_off_the_keypoint():
    """The hole 3 cm off the keypoint (a rim point nearer it than the others is the
    hottest there): the local peak reads that rim as distance 0 and is pulled off by
    ~1 mm or more; with the peak height free (log h quadratic in the position) the
    Gaussian heat gives the keypoint exactly, and the peak's height does not matter."""
    g = np.arange(-40, 41) * 0.007
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + [0.013, -0.021]
    pts = tilted(xy)
    centre = tilted(np.array([[0.03, 0.0]]))[0] - tilted(np.zeros((1, 2)))[0] + FLAT_KEY
    pts = pts[np.linalg.norm(pts - centre, axis=1) > 0.07]
    start = tilted(np.array([[0.02, 0.01]])) - tilted(np.zeros((1, 2))) + FLAT_KEY   # on the plane
    for peak_height in (1.0, 0.6):
        h, p, x0 = as_torch(rbf(pts, FLAT_KEY, 0.2, peak_height)[:, None], pts, start)
        local = fit_keypoints(h, p, x0, radius=0.2)[0, 0].numpy()
        free = fit_keypoints(h, p, x0, radius=0.2, peak="free")[0, 0].numpy()
        assert np.linalg.norm(local - FLAT_KEY) > 5e-4
        assert np.linalg.norm(free - FLAT_KEY) < 1e-6


def test_support_is_the_points_within_8_cm_read_against_its_reference_and_the_scan():
    """Counts by exact distances (a point at 7.9 cm counts, one at 8.1 cm does not); the
    hole mask divides each count by its reference and then by the scan's median of that
    ratio, so a scan twice as dense (or an animal half the size) reads the same."""
    X = torch.zeros(1, 2, 3, dtype=torch.float64)
    X[0, 1, 0] = 1.0
    pts = torch.tensor([[[0.0, 0.05, 0.0], [0.0, 0.0, 0.079], [0.081, 0.0, 0.0], [1.0, 0.0, 0.0]]],
                       dtype=torch.float64)
    assert SUPPORT_RADIUS == 0.08
    assert support_counts(pts, X).tolist() == [[2.0, 1.0]]
    ref = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
    support = torch.tensor([ref], dtype=torch.float64)
    assert not hole_mask(support, ref).any()                      # every ratio 1
    support[0, 2] = 10.0                                          # 1/3 of its reference
    assert hole_mask(support, ref).tolist() == [[False, False, True, False, False, False]]
    assert torch.equal(hole_mask(2 * support, ref), hole_mask(support, ref))
    support[0, 2] = 15.0                                          # exactly half: not a hole
    assert not hole_mask(support, ref).any()
    with pytest.raises(SemkpError, match="support_ref has 5 keypoints, the heat 6"):
        hole_mask(support, ref[:5])


def test_the_peak_hole_takes_the_free_fit_only_where_a_keypoint_lost_its_support():
    """Three keypoints on one plane: the first in a hole 3 cm off it (its cameras
    missing: 156 points within 8 cm of its local fit, 421 on the complete grid), the
    others on the complete grid. With the complete grid's counts as the reference, the
    hole keypoint gets the free peak's exact answer and the others the local fit's."""
    g = np.arange(-60, 61) * 0.007
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + [0.013, -0.021]
    full = tilted(xy)
    shift = lambda uv: tilted(np.array([uv]))[0] - tilted(np.zeros((1, 2)))[0]
    others = [FLAT_KEY + shift([-0.25, 0.1]), FLAT_KEY + shift([0.1, -0.25])]
    pts = full[np.linalg.norm(full - (FLAT_KEY + shift([0.03, 0.0])), axis=1) > 0.07]
    heat = np.stack([rbf(pts, k, 0.2) for k in [FLAT_KEY] + others], 1)
    start = np.stack([FLAT_KEY + shift([0.02, 0.01])] + [k + shift([0.01, -0.01]) for k in others])
    h, p, x0 = as_torch(heat, pts, start)
    ref = support_counts(*as_torch(full, np.stack([FLAT_KEY] + others)))[0].tolist()
    local = fit_keypoints(h, p, x0, radius=0.2)[0]
    free = fit_keypoints(h, p, x0, radius=0.2, peak="free")[0]
    hole = fit_keypoints(h, p, x0, radius=0.2, peak="hole", support_ref=ref)[0]
    assert torch.equal(hole[0], free[0]) and torch.equal(hole[1:], local[1:])
    assert np.linalg.norm(hole[0].numpy() - FLAT_KEY) < 1e-6
    assert np.linalg.norm(local[0].numpy() - FLAT_KEY) > 5e-4
    # against a reference as sparse as the hole, no keypoint is in one: the local fit
    sparse = fit_keypoints(h, p, x0, radius=0.2, peak="hole",
                           support_ref=support_counts(p, local[None])[0].tolist())[0]
    assert torch.equal(sparse, local)


def test_the_peak_blend_is_the_share_weighted_mean_of_the_two_fits():
    """The hole scene above: share 0 is the local fit, share 1 the free one (its exact
    answer in the hole), 0.25 the point a quarter of the way from the one to the other,
    for every keypoint."""
    g = np.arange(-60, 61) * 0.007
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + [0.013, -0.021]
    full = tilted(xy)
    shift = lambda uv: tilted(np.array([uv]))[0] - tilted(np.zeros((1, 2)))[0]
    other = FLAT_KEY + shift([-0.25, 0.1])
    pts = full[np.linalg.norm(full - (FLAT_KEY + shift([0.03, 0.0])), axis=1) > 0.07]
    heat = np.stack([rbf(pts, FLAT_KEY, 0.2), rbf(pts, other, 0.2)], 1)
    start = np.stack([FLAT_KEY + shift([0.02, 0.01]), other + shift([0.01, -0.01])])
    h, p, x0 = as_torch(heat, pts, start)
    local = fit_keypoints(h, p, x0, radius=0.2)[0]
    free = fit_keypoints(h, p, x0, radius=0.2, peak="free")[0]
    blend = lambda a: fit_keypoints(h, p, x0, radius=0.2, peak="blend", share=a)[0]
    assert torch.equal(blend(0.0), local) and torch.allclose(blend(1.0), free, atol=1e-12)
    assert torch.allclose(blend(0.25), 0.75 * local + 0.25 * free, atol=1e-12)
    hole = np.linalg.norm(local[0].numpy() - free[0].numpy())
    assert hole > 5e-4 and np.linalg.norm(blend(0.25)[0].numpy() - local[0].numpy()) == pytest.approx(hole / 4)
    assert np.linalg.norm(free[0].numpy() - FLAT_KEY) < 1e-6
    # with_free: the fit asked for and the free one from one selection, each bit for bit
    # as its own call gives it (the missing-camera reading takes both this way)
    for peak in ("local", "blend", "free"):
        fit, also = fit_keypoints(h, p, x0, radius=0.2, peak=peak, share=0.25, with_free=True)
        assert torch.equal(fit[0], fit_keypoints(h, p, x0, radius=0.2, peak=peak, share=0.25)[0])
        assert torch.equal(also[0], free)
    off = fit_keypoints(h, p, x0, radius=0.0, with_free=True)
    assert torch.equal(off[0], x0) and torch.equal(off[1], x0)


def test_on_a_curved_surface_the_fit_stays_within_its_tangent_plane_error():
    """A sphere of 0.5 m radius (tighter than a leg top's flank), started on it 3 cm off:
    the keypoint found to a millimetre (the tangent plane at the start lies 0.9 mm off
    the sphere 3 cm away)."""
    pts = sphere_cap()
    pts = pts[np.linalg.norm(pts - KEY, axis=1) > 0.004]
    h, p, x0 = as_torch(rbf(pts, KEY, 0.2)[:, None], pts, on_sphere(KEY + [0.03, 0.0, 0.0])[None])
    x = fit_keypoints(h, p, x0, radius=0.2)[0, 0].numpy()
    assert np.linalg.norm(x - KEY) < 1e-3


def test_outlying_heats_barely_move_the_fit():
    """A tenth of the fitted points given random heats: the soft-L1 loss keeps the
    keypoint within a few millimetres."""
    pts = sphere_cap()
    heat = rbf(pts, KEY, 0.2)
    rng = np.random.default_rng(1)
    near = np.flatnonzero(np.linalg.norm(pts - KEY, axis=1) < 0.2)
    bad = rng.choice(near, len(near) // 10, replace=False)
    heat[bad] = rng.uniform(0.2, 1.0, len(bad))
    h, p, x0 = as_torch(heat[:, None], pts, KEY[None])
    x = fit_keypoints(h, p, x0, radius=0.2)[0, 0].numpy()
    assert np.linalg.norm(x - KEY) < 0.005


def test_the_start_is_kept_where_the_fit_cannot_be_trusted():
    pts = sphere_cap()
    start = (KEY + [0.02, 0.0, 0.0])[None]
    # radius 0: off
    h, p, x0 = as_torch(rbf(pts, KEY, 0.2)[:, None], pts, start)
    assert torch.equal(fit_keypoints(h, p, x0, radius=0.0), x0)
    # fewer than MIN_POINTS points within the radius: the start
    few = pts[np.argsort(np.linalg.norm(pts - start[0], axis=1))[:MIN_POINTS - 1]]
    h, p, x0 = as_torch(rbf(few, KEY, 0.2)[:, None], few, start)
    assert torch.equal(fit_keypoints(h, p, x0, radius=0.2), x0)
    # a heat with no peak (all zero): the start
    h, p, x0 = as_torch(np.zeros((len(pts), 1)), pts, start)
    assert torch.equal(fit_keypoints(h, p, x0, radius=0.2), x0)


def test_channels_and_scans_are_fitted_independently():
    """Two scans of two keypoints each, in one call: each as fitted alone."""
    pts = sphere_cap()
    key2 = np.array([-0.1, 0.1, np.sqrt(0.25 - 0.02)])
    heat = np.stack([rbf(pts, KEY, 0.2), rbf(pts, key2, 0.15)], 1)
    starts = on_sphere(np.stack([KEY + 0.02, key2 - 0.02]))
    h, p, x0 = as_torch(heat, pts, starts)
    both = fit_keypoints(torch.cat([h, h.flip(-1)]), torch.cat([p, p]),
                         torch.cat([x0, x0.flip(1)]), radius=0.2)
    for b, order in ((0, (KEY, key2)), (1, (key2, KEY))):
        for j, want in enumerate(order):
            alone = fit_keypoints(h[..., [0 if want is KEY else 1]], p, x0[:, [0 if want is KEY else 1]], radius=0.2)
            assert torch.allclose(both[b, j], alone[0, 0], atol=1e-9)
            assert np.linalg.norm(both[b, j].numpy() - want) < 1e-3


@pytest.mark.parametrize("kw, message", [
    ({"radius": -0.1}, "heat fit: radius = -0.1, expected >= 0 metres (0: off)"),
    ({"radius": 0.2, "min_relative": 1.0}, "heat fit: min_relative = 1.0, expected in (0, 1)"),
    ({"radius": 0.2, "robust_scale": 0.0}, "heat fit: robust_scale = 0.0, expected > 0 metres"),
])
def test_bad_knobs_are_refused_with_their_name(kw, message):
    pts = sphere_cap(200)
    h, p, x0 = as_torch(rbf(pts, KEY, 0.2)[:, None], pts, KEY[None])
    with pytest.raises(SemkpError, match=message.replace("(", r"\(").replace(")", r"\)")):
        fit_keypoints(h, p, x0, **kw)
    with pytest.raises(SemkpError, match="heat_fit = -1"):
        DecoderSettings(heat_fit=-1.0).check()
    with pytest.raises(SemkpError, match="heat fit: peak = 'top', expected one of local, free, hole"):
        fit_keypoints(h, p, x0, radius=0.2, peak="top")
    with pytest.raises(SemkpError, match="heat_fit_peak = 'top', expected one of local, free, hole"):
        DecoderSettings(heat_fit_peak="top").check()
    with pytest.raises(SemkpError, match="heat fit: peak 'hole' needs support_ref"):
        fit_keypoints(h, p, x0, radius=0.2, peak="hole")
    with pytest.raises(SemkpError, match="heat fit: peak 'hole' needs support_ref.*got \\[0.0\\]"):
        fit_keypoints(h, p, x0, radius=0.2, peak="hole", support_ref=[0.0])
    with pytest.raises(SemkpError, match="hole_support = 0.0, expected in"):
        fit_keypoints(h, p, x0, radius=0.2, peak="hole", support_ref=[10.0], hole_support=0.0)
    with pytest.raises(SemkpError, match="^shape decoder: peak 'hole' needs support_ref"):
        DecoderSettings(heat_fit=0.2, heat_fit_peak="hole").check()
    DecoderSettings(heat_fit=0.0, heat_fit_peak="hole").check()   # the fit off: nothing to read
    with pytest.raises(SemkpError, match=r"^heat fit: share = 1.5, expected the free fit's share in \[0, 1\]"):
        fit_keypoints(h, p, x0, radius=0.2, peak="blend", share=1.5)
    with pytest.raises(SemkpError, match=r"^shape decoder: share = -0.1, expected"):
        DecoderSettings(heat_fit=0.2, heat_fit_peak="blend", heat_fit_share=-0.1).check()


def test_the_shape_decoder_fits_the_searched_keypoints():
    """Six keypoints on a sphere's cap, each in a 5 cm hole of the cloud, exact RBF heats:
    without the fit the decoder returns the rims' means, with it the keypoints; the
    search's energy and d2 (the plausibility) are the same either way."""
    rng = np.random.default_rng(2)
    pts = sphere_cap(20000, radius=1.2)
    az = np.linspace(0, 2 * np.pi, 6, endpoint=False) + 0.3
    tilt = 0.45
    K = 1.2 * np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az),
                        np.full(6, np.cos(tilt))], 1)
    keep = np.ones(len(pts), bool)
    for k in K:
        keep &= np.linalg.norm(pts - k, axis=1) > 0.05
    pts = pts[keep]
    heat = np.stack([rbf(pts, k, 0.2) for k in K], 1)
    herd = K[None] + rng.normal(0, 0.01, (50, 6, 3))
    model = ShapeModel.fit(herd, CATTLE.flip_permutation)
    h, p = torch.tensor(heat, dtype=torch.float32), torch.tensor(pts, dtype=torch.float32)
    off = decode_scan(h, p, model, DecoderSettings(weight=0.1))
    on = decode_scan(h, p, model, DecoderSettings(weight=0.1, heat_fit=0.25))
    assert np.linalg.norm(off.keypoints - K, axis=1).min() > 0.04
    assert np.linalg.norm(on.keypoints - K, axis=1).max() < 0.003
    assert on.energy == off.energy and on.d2 == off.d2 and (on.index == off.index).all()
