"""PointNet++ backbone: neighbourhood ops against brute force, shapes, gradients, the
precompute/in-forward equivalence, and overfitting one small scan."""
from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from semkp.models import build_backbone
from semkp.models import sampling

# A model small enough for tiny clouds: 4 levels down to 4 points, a quarter of the width.
TINY = dict(npoint=(64, 16, 8, 4), radius=(0.3, 0.6, 1.0, 2.0), nsample=(8, 8, 4, 4), width=0.25)


def cloud(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) float32 points on an ellipsoid about 1.2 m long, randomly ordered."""
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return (v / np.linalg.norm(v, axis=1, keepdims=True) * [0.3, 0.6, 0.35]).astype(np.float32)


def brute_fps(p: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    d = np.full(len(p), np.inf)
    out = [start]
    for _ in range(k - 1):
        d = np.minimum(d, ((p - p[out[-1]]) ** 2).sum(1))
        out.append(int(d.argmax()))
    return np.array(out)


def covering_radius(p: np.ndarray, idx: np.ndarray) -> float:
    """Largest distance from a point to its nearest pick (what FPS greedily minimises)."""
    return float(np.sqrt(((p[:, None] - p[idx][None]) ** 2).sum(-1).min(1).max()))


# ------------------------------------------------------------------------------ sampling
def test_exact_fps_equals_brute_force_numpy_and_torch():
    p = cloud(300, seed=1)
    ref = brute_fps(p, 40)
    np.testing.assert_array_equal(sampling.farthest_point_sample(p, 40, method="exact"), ref)
    got = sampling.farthest_point_sample_torch(torch.from_numpy(np.stack([p, p[::-1].copy()])), 40)
    np.testing.assert_array_equal(got[0].numpy(), ref)
    np.testing.assert_array_equal(got[1].numpy(), brute_fps(p[::-1].copy(), 40))


def test_bucket_fps_is_deterministic_and_covers_like_exact_fps():
    # fpsample's bucket FPS is not pick-for-pick exact FPS; check what FPS is for:
    # distinct picks that cover the cloud as tightly as exact FPS does.
    p = cloud(3000, seed=2)
    got = sampling.farthest_point_sample(p, 300, method="bucket")
    assert got.dtype == np.int64 and len(np.unique(got)) == 300 and got.min() >= 0 and got.max() < 3000
    np.testing.assert_array_equal(got, sampling.farthest_point_sample(p, 300, method="bucket"))
    exact = sampling.farthest_point_sample(p, 300, method="exact")
    assert covering_radius(p, got) <= 1.1 * covering_radius(p, exact)
    # picks come in FPS order: every prefix covers as well as exact FPS's prefix
    for k in (10, 50, 150):
        assert covering_radius(p, got[:k]) <= 1.15 * covering_radius(p, exact[:k])


def test_ball_query_equals_brute_force_numpy_and_torch():
    p = cloud(500, seed=3)
    centers_idx = sampling.farthest_point_sample(p, 50, method="exact")
    c = p[centers_idx]
    radius, nsample = 0.1, 8
    d = np.sqrt(((c[:, None] - p[None]) ** 2).sum(-1))
    got = sampling.ball_query(p, c, radius, nsample)
    got_t = sampling.ball_query_torch(torch.from_numpy(p)[None], torch.from_numpy(c)[None],
                                      radius, nsample, chunk=7)[0].numpy()
    assert got.shape == (50, nsample) and got_t.shape == (50, nsample)
    padded = 0
    for i in range(50):
        order = np.argsort(d[i], kind="stable")
        inside = order[d[i][order] < radius][:nsample]
        assert inside[0] == centers_idx[i]  # the centre is its own nearest point
        expect = np.concatenate([inside, np.full(nsample - len(inside), inside[0])])
        padded += len(inside) < nsample
        for g in (got[i], got_t[i]):
            assert set(g) == set(inside)
            np.testing.assert_array_equal(np.sort(g), np.sort(expect))  # pads repeat the nearest
    assert 0 < padded < 50  # both capped and padded balls were exercised


def test_ball_query_with_fewer_points_than_the_cap():
    p = cloud(5, seed=4)
    got = sampling.ball_query(p, p[:2], 10.0, 8)
    assert got.shape == (2, 8) and set(got[0]) == set(range(5))
    got_t = sampling.ball_query_torch(torch.from_numpy(p)[None], torch.from_numpy(p[:2])[None], 10.0, 8)
    assert got_t.shape == (1, 2, 8) and set(got_t[0, 0].tolist()) == set(range(5))


def test_three_nn_equals_brute_force_numpy_and_torch():
    fine, coarse = cloud(400, seed=5), cloud(30, seed=6)
    d2 = ((fine[:, None].astype(np.float64) - coarse[None]) ** 2).sum(-1)
    idx_ref = np.argsort(d2, axis=1)[:, :3]
    w_ref = 1.0 / (np.take_along_axis(d2, idx_ref, 1) + 1e-8)
    w_ref /= w_ref.sum(1, keepdims=True)
    idx, w = sampling.three_nn(fine, coarse)
    idx_t, w_t = sampling.three_nn_torch(torch.from_numpy(fine)[None], torch.from_numpy(coarse)[None], chunk=64)
    for i, ww in ((idx, w), (idx_t[0].numpy(), w_t[0].numpy())):
        np.testing.assert_array_equal(i, idx_ref)
        np.testing.assert_allclose(ww, w_ref, rtol=1e-4, atol=1e-6)
        assert ww.dtype == np.float32


def test_three_nn_copies_coincident_points():
    p = cloud(50, seed=7)
    idx, w = sampling.three_nn(p, p[:10])
    np.testing.assert_array_equal(idx[:10, 0], np.arange(10))
    np.testing.assert_allclose(w[:10, 0], 1.0, atol=1e-4)


def test_gather_per_cloud():
    x = torch.arange(2 * 5 * 3, dtype=torch.float32).view(2, 5, 3)
    idx = torch.tensor([[[0, 4]], [[1, 1]]])
    got = sampling.gather(x, idx)
    assert got.shape == (2, 1, 2, 3)
    torch.testing.assert_close(got[0, 0], x[0, [0, 4]])
    torch.testing.assert_close(got[1, 0], x[1, [1, 1]])


# --------------------------------------------------------------------------------- model
@pytest.mark.parametrize("kw", [
    {},
    {"output_activation": "none", "xyz_features": True, "dropout": 0.0},
    {"pool": "max_mean"},
    {"radius": ((0.15, 0.3), 0.6, (0.8, 1.2), 2.0), "nsample": ((4, 8), 8, (4, 4), 4),
     "sa_mlps": (((8, 8, 16), (16, 16, 32)), (64, 64, 128), ((64, 64), (64, 128)), (256, 256, 512))},
], ids=["ssg", "identity-xyz", "max-mean", "msg"])
def test_shapes_range_and_gradients(kw):
    torch.manual_seed(0)
    model = build_backbone("pointnet2", "paper", out_channels=6, **{**TINY, **kw})
    pts = torch.from_numpy(np.stack([cloud(200, 0), cloud(200, 1)]))
    out = model(pts)
    assert out.shape == (2, 200, 6) and out.dtype == torch.float32
    if kw.get("output_activation") != "none":
        assert out.min() >= 0 and out.max() <= 1
    out.square().mean().backward()
    for name, prm in model.named_parameters():
        assert prm.grad is not None and torch.isfinite(prm.grad).all(), name
        assert prm.grad.abs().sum() > 0, name


def test_width_scales_parameters():
    small = sum(p.numel() for p in build_backbone("pointnet2", "paper", width=0.5).parameters())
    full = sum(p.numel() for p in build_backbone("pointnet2", "paper").parameters())
    assert 3.5 < full / small < 4.5  # widths halve, so weight matrices shrink ~4x


def test_precompute_matches_forward_search_and_pickles():
    torch.manual_seed(0)
    model = build_backbone("pointnet2", "paper", **TINY).eval()
    pts_np = np.stack([cloud(150, 2), cloud(150, 3)])
    pre = pickle.loads(pickle.dumps(model.make_precompute()))  # what DataLoader workers receive
    nbrs = pre(pts_np)
    sizes = pre.sizes(150)
    assert sizes == [150, 64, 16, 8, 4]
    assert nbrs["sa1_idx"].shape == (2, 64) and nbrs["sa1_group0"].shape == (2, 64, 8)
    assert nbrs["fp1_idx"].shape == (2, 150, 3) and nbrs["fp1_weight"].dtype == torch.float32
    pts = torch.from_numpy(pts_np)
    with torch.no_grad():
        torch.testing.assert_close(model(pts, nbrs), model(pts), rtol=0, atol=0)


def test_torch_search_matches_cpu_search():
    # Below 1024 points the CPU path runs exact FPS, so both paths pick the same points.
    torch.manual_seed(0)
    model = build_backbone("pointnet2", "paper", **TINY).eval()
    pts = torch.from_numpy(np.stack([cloud(150, 4), cloud(150, 5)]))
    cpu, dev = model.make_precompute()(pts.numpy()), model.make_precompute().torch(pts)
    assert cpu.keys() == dev.keys()
    for key in cpu:
        if "group" in key:  # same sets; order among equal distances may differ
            torch.testing.assert_close(cpu[key].sort(-1).values, dev[key].sort(-1).values, rtol=0, atol=0)
        elif "weight" in key:
            torch.testing.assert_close(cpu[key], dev[key], rtol=1e-4, atol=1e-6)
        else:
            torch.testing.assert_close(cpu[key], dev[key], rtol=0, atol=0)
    model.search = "torch"
    with torch.no_grad():
        torch.testing.assert_close(model(pts), model(pts, cpu), rtol=1e-4, atol=1e-5)


def test_mismatched_neighbourhoods_are_refused():
    model = build_backbone("pointnet2", "paper", **TINY)
    nbrs = model.make_precompute()(np.stack([cloud(150, 0)]))
    with pytest.raises(ValueError, match="neighbourhoods are for"):
        model(torch.from_numpy(np.stack([cloud(120, 0)])), nbrs)


def _one_layer_group(pool: str):
    """A _GroupMLP of one Linear + BN + ReLU layer (4 channels), in eval mode."""
    from semkp.models.pointnet2 import _GroupMLP
    torch.manual_seed(0)
    return _GroupMLP(0, 1.0, [4], pool).eval()


def test_mean_pool_is_the_mean_over_distinct_points_and_ignores_padding():
    xyz = torch.tensor([[[0.0, 0, 0], [0.3, 0, 0], [0, 0.4, 0], [-0.2, 0.1, 0.5]]])
    centers = xyz[:, :1]
    full = torch.tensor([[[0, 1, 2, 3]]])
    padded = torch.tensor([[[0, 1, 2, 3, 0, 0, 0]]])  # ball_query pads with the nearest (the centre)
    g = _one_layer_group("max_mean")
    with torch.no_grad():
        a, b = g(xyz, None, centers, full), g(xyz, None, centers, padded)
        h = torch.relu(g.bn0(g.lin_xyz(xyz[0] - centers[0])))  # (4 points, 4 channels)
    assert a.shape == (1, 1, 8) and g.out_channels == 8
    torch.testing.assert_close(a, b, rtol=0, atol=1e-6)
    torch.testing.assert_close(a[0, 0, :4], h.max(0).values)
    torch.testing.assert_close(a[0, 0, 4:], h.mean(0))


def test_only_the_mean_pool_sees_a_gap_inside_the_ball():
    # Points on a line through the centre: one layer is monotone along the line, so each
    # channel's max is at one of the two ends; taking out an inner point keeps the max.
    line = torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0])
    xyz = torch.stack([line, 0.5 * line, torch.zeros(5)], -1)[None]
    centers = xyz[:, 2:3]
    whole, gap = torch.tensor([[[2, 0, 1, 3, 4]]]), torch.tensor([[[2, 0, 1, 4, 2]]])
    for pool, sees in (("max", False), ("max_mean", True)):
        g = _one_layer_group(pool)
        with torch.no_grad():
            a, b = g(xyz, None, centers, whole), g(xyz, None, centers, gap)
        torch.testing.assert_close(a[..., :4], b[..., :4], rtol=0, atol=1e-6)
        assert bool((a - b).abs().max() > 1e-3) is sees


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="one entry per level"):
        build_backbone("pointnet2", "paper", npoint=(64, 16), radius=(0.1,))
    with pytest.raises(ValueError, match="output_activation"):
        build_backbone("pointnet2", "paper", output_activation="tanh")
    with pytest.raises(ValueError, match="pool must be one of max, max_mean, got 'mean'"):
        build_backbone("pointnet2", "paper", pool="mean")


@pytest.mark.slow
def test_overfits_one_scan():
    """1024 points, 6 RBF heat channels: argmax RMSE under 2 cm within a few hundred steps.

    About 150-250 steps (3-5 s on one core) get there; the budget is 400.
    """
    torch.manual_seed(0)
    p = cloud(1024, seed=8)  # ~1.2 m ellipsoid: median spacing ~2 cm at 1024 points
    anchors = np.array([[0.3, 0.3, 0], [0.3, -0.3, 0], [0, 0.6, 0], [0, -0.6, 0],
                        [-0.3, -0.3, 0], [-0.3, 0.3, 0]], dtype=np.float32)
    kp_index = np.argmin(((anchors[:, None] - p[None]) ** 2).sum(-1), axis=1)
    d = np.linalg.norm(p[:, None] - p[kp_index][None], axis=-1)  # (n, 6) m
    # 10 cm wide peaks: the nearest neighbour of a keypoint (~2 cm) still scores 4 % lower
    target = torch.from_numpy(np.exp(-(d / 0.1) ** 2).astype(np.float32))[None]
    model = build_backbone("pointnet2", "paper", out_channels=6, npoint=(256, 64, 16, 8), radius=(0.1, 0.2, 0.4, 0.8),
                      nsample=(16, 16, 16, 8), width=0.5, dropout=0.0)
    pts = torch.from_numpy(p)[None]
    nbrs = model.make_precompute()(p[None])
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)

    def kp_rmse():
        with torch.no_grad():
            pred = model.eval()(pts, nbrs)[0].argmax(0).numpy()
        model.train()
        return float(np.sqrt(((p[pred] - p[kp_index]) ** 2).sum(-1).mean()))

    for step in range(400):
        opt.zero_grad()
        torch.nn.functional.mse_loss(model(pts, nbrs), target).backward()
        opt.step()
        if step >= 100 and step % 50 == 49 and kp_rmse() < 0.02:
            break
    assert kp_rmse() < 0.02


def test_a_checkpoint_config_with_the_old_activation_name_still_builds():
    # checkpoints written before the rename (the bundled model among them) say `activation`
    from semkp.models import backbone_config, complete_backbone_config
    old = backbone_config("pointnet2")
    old["activation"] = old.pop("output_activation")
    del old["workers"]  # and an argument it lacks comes from conf/backbone/pointnet2.yaml
    full = complete_backbone_config(old)
    assert "activation" not in full and full["output_activation"] == "sigmoid"
    assert full["workers"] == backbone_config("pointnet2")["workers"]
    del old["pool"]  # written before 2026-12-24: the max-pool it was trained with
    assert complete_backbone_config(old)["pool"] == "max"
    from hydra.utils import instantiate
    assert instantiate(full).output_activation == "sigmoid"
