"""KPConv backbone: neighbourhood ops against brute force, kernel points, the network."""
from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from semkp.models import build_backbone
from semkp.models import kpconv_ops as ops
from semkp.models.kpconv import KPConv, KPConvNet, _Aggregate, _MaxPool, _Neighbourhood
from semkp.shapes import ellipsoid_cloud


@pytest.fixture(autouse=True)
def _kernel_cache(tmp_path_factory, monkeypatch):
    # Keep the fitted kernel out of the user's ~/.cache during tests.
    monkeypatch.setenv("SEMKP_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


def small_net(**kw) -> KPConvNet:
    args = dict(first_features=16, num_levels=3, blocks=(1, 1, 1), first_grid=0.02,
                max_neighbors=(16, 20, 24), out_channels=6)
    args.update(kw)
    return build_backbone("kpconv", "paper", **args)


# --------------------------------------------------------------------------- grid
def test_grid_subsample_matches_per_cell_barycentres():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.1, 0.1, size=(400, 3))
    batch = np.repeat([0, 1], 200)
    dl = 0.03
    sub, sub_b, inv = ops.grid_subsample(pts, batch, dl)

    cells: dict = {}
    for p, b in zip(pts, batch):  # brute force: one dict entry per (cloud, cell)
        cells.setdefault((b, *np.floor(p / dl).astype(int)), []).append(p)
    ref = sorted((k[0], *np.mean(v, axis=0)) for k, v in cells.items())
    got = sorted((b, *p) for b, p in zip(sub_b, sub))
    assert len(got) == len(ref)
    np.testing.assert_allclose(np.array(got), np.array(ref), atol=1e-12)
    # each point's cell holds its barycentre, in its cloud
    assert np.all(sub_b[inv] == batch)
    assert np.all(np.floor(sub[inv] / dl) == np.floor(pts / dl))
    # packed cloud by cloud
    assert np.all(np.diff(sub_b) >= 0)


# --------------------------------------------------------------------------- search
def _brute_within(q, s, r):
    d = np.linalg.norm(q[:, None] - s[None], axis=-1)
    return d, d < r


def test_radius_neighbors_equal_brute_force_sets_and_respect_the_cap():
    rng = np.random.default_rng(2)
    s = rng.uniform(0, 0.3, size=(300, 3))
    q = rng.uniform(0, 0.3, size=(120, 3))
    s_b = np.repeat([0, 1, 2], 100)
    q_b = np.repeat([0, 1, 2], 40)
    r = 0.08
    d, within = _brute_within(q, s, r)
    within &= q_b[:, None] == s_b[None]
    true_counts = within.sum(1)

    big = int(true_counts.max()) + 3
    idx = ops.radius_neighbors(q, s, r, big, q_b, s_b)
    assert idx.shape == (120, big)
    for i in range(len(q)):
        got = set(idx[i][idx[i] < len(s)].tolist())
        assert got == set(np.flatnonzero(within[i]).tolist())
        assert np.all(idx[i][len(got):] == len(s))  # shadow index pads the tail

    cap = 5
    idx = ops.radius_neighbors(q, s, r, cap, q_b, s_b)
    assert idx.shape == (120, cap)
    for i in range(len(q)):
        got = idx[i][idx[i] < len(s)]
        assert len(got) == min(cap, true_counts[i])
        assert set(got.tolist()) <= set(np.flatnonzero(within[i]).tolist())
        if true_counts[i] > cap:  # the cap keeps the nearest ones
            rest = np.setdiff1d(np.flatnonzero(within[i]), got)
            assert d[i, got].max() <= d[i, rest].min()


def test_nearest_neighbor_matches_brute_force_per_cloud():
    rng = np.random.default_rng(3)
    s = rng.uniform(0, 0.5, size=(200, 3))
    q = rng.uniform(0, 0.5, size=(90, 3))
    s_b = np.repeat([0, 1], 100)
    q_b = np.repeat([0, 1], 45)
    d = np.linalg.norm(q[:, None] - s[None], axis=-1)
    d[q_b[:, None] != s_b[None]] = np.inf
    np.testing.assert_array_equal(ops.nearest_neighbor(q, s, q_b, s_b), d.argmin(1))


def test_precompute_pyramid_is_consistent_and_never_crosses_clouds():
    pts = np.stack([ellipsoid_cloud(600, (0.3, 0.1, 0.2), seed=s) for s in range(3)])
    pre = ops.KPConvNeighbourhoods(first_grid=0.02, num_levels=3, max_neighbors=(12, 16, 20))
    out = pickle.loads(pickle.dumps(pre))(pts)  # picklable for DataLoader workers
    flat = pts.reshape(-1, 3).astype(np.float64)
    fb = np.repeat(np.arange(3), 600)
    for l in range(3):
        p, b, nb = (out[f"{k}_{l}"].numpy() for k in ("points", "batch", "neighbors"))
        n = len(p)
        assert nb.shape == (n, pre.max_neighbors[l])
        ok = nb < n
        assert ok[:, 0].all()  # every point is its own neighbour
        assert np.all(b[np.where(ok, nb, 0)][ok] == np.repeat(b[:, None], nb.shape[1], 1)[ok])
        # neighbours are within the radius
        dist = np.linalg.norm(p[np.where(ok, nb, 0)] - p[:, None], axis=-1)
        assert np.all(dist[ok] < pre.radii()[l] + 1e-6)
        if l + 1 < 3:
            pc, bc = out[f"points_{l + 1}"].numpy(), out[f"batch_{l + 1}"].numpy()
            up = out[f"upsamples_{l}"].numpy()
            d = np.linalg.norm(p[:, None] - pc[None], axis=-1)
            d[b[:, None] != bc[None]] = np.inf
            np.testing.assert_allclose(d[np.arange(n), up], d.min(1), atol=1e-6)
            pools = out[f"pools_{l}"].numpy()
            okp = pools < n
            assert np.all(b[np.where(okp, pools, 0)][okp] == np.repeat(bc[:, None], pools.shape[1], 1)[okp])
    p0, b0 = out["points_0"].numpy(), out["batch_0"].numpy()
    d = np.linalg.norm(flat[:, None] - p0[None], axis=-1)
    d[fb[:, None] != b0[None]] = np.inf
    np.testing.assert_allclose(d[np.arange(len(flat)), out["input_upsample"].numpy()], d.min(1), atol=1e-6)


def test_calibrated_caps_cover_the_quantile():
    clouds = [ellipsoid_cloud(800, (0.3, 0.1, 0.2), seed=s) for s in range(2)]
    caps = ops.calibrate_max_neighbors(clouds, first_grid=0.02, num_levels=3, quantile=0.9)
    assert len(caps) == 3 and all(k >= 1 for k in caps)
    full = ops.KPConvNeighbourhoods(0.02, 3, 2.5, 128)(clouds[0][None])
    for l, k in enumerate(caps):
        nb = full[f"neighbors_{l}"].numpy()
        assert np.mean((nb < len(nb)).sum(1) <= k) >= 0.85  # most neighbourhoods uncut


# --------------------------------------------------------------------------- kernels
def test_kernel_points_fit_is_centred_inside_the_ball_and_deterministic(tmp_path):
    ops._KERNEL_MEMO.clear()  # a KPConv built by an earlier test memoised this fit
    kp = ops.kernel_points(15, "center", cache_dir=tmp_path / "a")
    assert kp.shape == (15, 3)
    np.testing.assert_array_equal(kp[0], 0.0)  # KPConv's fixed centre
    r = np.linalg.norm(kp, axis=1)
    assert r.max() < 1.0
    assert abs(r[1:].mean() - 0.66) < 1e-9  # KPConv's ratio
    dd = np.linalg.norm(kp[:, None] - kp[None], axis=-1) + np.eye(15)
    assert dd.min() > 0.4  # repulsion spread them (14 points on a 0.66 shell)
    assert len(list((tmp_path / "a").glob("*.npy"))) == 1
    ops._KERNEL_MEMO.clear()
    again = ops.kernel_points(15, "center", cache_dir=tmp_path / "a")  # from disk
    fresh, _ = ops.fit_kernel_points(15, "center")  # recomputed, same seed
    np.testing.assert_array_equal(kp, again)
    np.testing.assert_allclose(kp, fresh)


# --------------------------------------------------------------------------- autograd
def test_custom_autograd_functions_pass_gradcheck(monkeypatch):
    monkeypatch.setattr("semkp.models.kpconv_conv._CHUNK", 40)  # force several chunks
    g = torch.Generator().manual_seed(0)
    x = torch.randn(7, 3, dtype=torch.float64, generator=g, requires_grad=True)
    w = torch.rand(5, 4, 6, dtype=torch.float64, generator=g, requires_grad=True)
    idx = torch.randint(0, 7, (5, 6), generator=g)
    assert torch.autograd.gradcheck(lambda w, x: _Aggregate.apply(w, x, idx), (w, x))
    # influences arrive transposed (a strided view) from the deformable path
    wt = torch.rand(5, 6, 4, dtype=torch.float64, generator=g, requires_grad=True)
    assert torch.autograd.gradcheck(lambda w, x: _Aggregate.apply(w.transpose(1, 2), x, idx), (wt, x))
    xp = torch.randn(8, 3, dtype=torch.float64, generator=g, requires_grad=True)
    idx = torch.stack([torch.randperm(8, generator=g)[:4] for _ in range(5)])  # distinct per row
    assert torch.autograd.gradcheck(lambda x: _MaxPool.apply(x, idx), (xp,))


def _naive_kpconv(conv: KPConv, q, s, idx, x):
    """The definition, with the (Nq, K, 15, C) tensor a real layer never builds."""
    valid = idx < len(s)
    safe = torch.where(valid, idx, 0)
    rel = s[safe] - q[:, None]  # (Nq, K, 3)
    d = torch.linalg.norm(rel[:, :, None] - conv.kernel_points.to(q.dtype), dim=-1)  # (Nq, K, 15)
    h = (1 - d / conv.extent).clamp_min(0) * valid[..., None]
    full = h[..., None] * x[safe][:, :, None, :]  # (Nq, K, 15, C)
    out = torch.einsum("nkjc,jco->no", full, conv.weight.to(q.dtype))
    return out / valid.sum(1, keepdim=True).clamp_min(1)


@pytest.mark.parametrize("deformable", [False, True])
def test_kpconv_matches_its_definition_and_gradcheck(deformable):
    torch.manual_seed(0)
    kernel = ops.kernel_points(15)
    conv = KPConv(3, 4, radius=0.1, extent=0.05, kernel=kernel, deformable=deformable).double()
    s = torch.rand(30, 3, dtype=torch.float64) * 0.2
    q = s[:12] + 0.01
    idx = torch.from_numpy(ops.radius_neighbors(q.numpy(), s.numpy(), 0.1, 8))
    assert (idx == 30).any()  # some shadow slots
    x = torch.randn(30, 3, dtype=torch.float64, requires_grad=True)
    nb = _Neighbourhood(q, s, idx)
    # zero-initialised offsets: a deformable conv starts as the rigid one
    torch.testing.assert_close(conv(nb, x), _naive_kpconv(conv, q, s, idx, x))
    if deformable:
        with torch.no_grad():
            conv.offset_conv.weight.normal_(0, 0.5)
    assert torch.autograd.gradcheck(lambda x: conv(_Neighbourhood(q, s, idx), x), (x,), fast_mode=True)
    if deformable:  # the offsets learn: gradient through the influences
        w = conv.offset_conv.weight.detach().clone().requires_grad_(True)
        assert torch.autograd.gradcheck(
            lambda w: torch.func.functional_call(
                conv, {"offset_conv.weight": w}, (_Neighbourhood(q, s, idx), x.detach())
            ),
            (w,),
            fast_mode=True,
        )


# --------------------------------------------------------------------------- network
@pytest.mark.parametrize(
    "kw",
    [{}, {"down": "maxpool"}, {"deformable": True, "deform_from_level": 1},
     {"in_features": "ones_xyz", "kernel_rotation": "layer", "output_activation": "none"}],
    ids=["strided", "maxpool", "deformable", "xyz-layer-rot"],
)
def test_forward_shapes_and_gradients(kw):
    torch.manual_seed(0)
    net = small_net(**kw)
    pts = torch.from_numpy(np.stack([ellipsoid_cloud(300, (0.2, 0.08, 0.12), seed=s) for s in range(2)]))
    y = net(pts)
    assert y.shape == (2, 300, 6)
    assert torch.isfinite(y).all()
    if kw.get("output_activation", "sigmoid") == "sigmoid":
        assert ((y > 0) & (y < 1)).all()
    loss = (y - 0.3).pow(2).mean() + net.regularizer()
    loss.backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    # nearly every tensor gets signal (zero-initialised offsets start at an exact 0)
    assert sum(float(p.grad.abs().sum() > 0) for p in net.parameters()) >= 0.9 * len(list(net.parameters()))
    if kw.get("deformable"):
        assert net.regularizer().item() > 0


def test_precompute_path_equals_in_forward_path():
    torch.manual_seed(0)
    net = small_net().eval()
    pts = torch.from_numpy(np.stack([ellipsoid_cloud(256, (0.2, 0.08, 0.12), seed=s) for s in range(2)]))
    nbrs = pickle.loads(pickle.dumps(net.make_precompute()))(pts.numpy())
    with torch.no_grad():
        np.testing.assert_allclose(net(pts, nbrs).numpy(), net(pts).numpy(), atol=1e-6)


def test_neighbourhoods_of_other_points_are_refused():
    net = small_net()
    pts = torch.from_numpy(ellipsoid_cloud(256, (0.2, 0.08, 0.12))[None])
    nbrs = net.make_precompute()(pts[:, :200].numpy())
    with pytest.raises(ValueError, match="make_precompute"):
        net(pts, nbrs)


def test_batch_elements_are_independent():
    torch.manual_seed(0)
    net = small_net().eval()
    a = ellipsoid_cloud(256, (0.2, 0.08, 0.12), seed=0)
    b = ellipsoid_cloud(256, (0.2, 0.08, 0.12), seed=1)
    with torch.no_grad():
        both = net(torch.from_numpy(np.stack([a, b])))
        alone = net(torch.from_numpy(b[None]))
    np.testing.assert_allclose(both[1].numpy(), alone[0].numpy(), atol=1e-5)


def _rbf_scan(n: int, seed: int = 0):
    """A scan and 6 keypoints on its points, with exp(-(d / 0.15 m)^2) targets."""
    pts = ellipsoid_cloud(n, (0.5, 0.175, 0.325), seed=seed)
    # Keypoints spread out, each alone in its 1 cm level-0 cell, so the argmax of the
    # nearest-upsampled output can land exactly on it.
    _, _, inv = ops.grid_subsample(pts, None, 0.01)
    alone = np.flatnonzero(np.bincount(inv)[inv] == 1)
    chosen = [alone[0]]
    for _ in range(5):  # farthest point order
        d = np.min(np.linalg.norm(pts[alone][:, None] - pts[chosen][None], axis=-1), axis=1)
        chosen.append(alone[int(d.argmax())])
    kp = pts[chosen]
    target = np.exp(-(np.linalg.norm(pts[:, None] - kp[None], axis=-1) / 0.15) ** 2)
    return pts, np.asarray(chosen), target.astype(np.float32)


def test_overfits_one_scan_to_under_2cm():
    torch.manual_seed(0)
    pts, kp_idx, target = _rbf_scan(1536)
    net = build_backbone("kpconv", "paper", first_features=32, num_levels=4, blocks=(1, 1, 1, 1), first_grid=0.01,
                    max_neighbors=(20, 25, 30, 30))
    p = torch.from_numpy(pts)[None]
    t = torch.from_numpy(target)[None]
    nbrs = net.make_precompute()(p.numpy())
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    rmse, step = np.inf, 0
    for step in range(1, 301):
        loss = (net(p, nbrs) - t).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step >= 80 and step % 20 == 0:  # judged as at inference: eval mode
            net.eval()
            with torch.no_grad():
                pred = pts[net(p, nbrs)[0].argmax(0).numpy()]
            net.train()
            rmse = float(np.sqrt(np.mean(np.sum((pred - pts[kp_idx]) ** 2, axis=1))))
            if rmse < 0.02:
                break
    assert rmse < 0.02, f"argmax RMSE {rmse * 100:.1f} cm after {step} steps"


def test_module_adds_the_deformable_regularizer_to_the_training_loss():
    """KeypointModule's training loss is the MSE plus KPConv's deformation losses (only
    when kernels are deformable); train/loss itself stays the MSE."""
    import warnings
    from functools import partial
    from semkp.module import KeypointModule

    pts = torch.from_numpy(np.stack([ellipsoid_cloud(256, (0.2, 0.08, 0.12), seed=s) for s in range(2)]))
    batch = {"points": pts, "target": torch.rand(2, 256, 6), "nbrs": None, "name": ["a", "b"]}
    for deformable in (False, True):
        torch.manual_seed(0)
        net = build_backbone("kpconv", "paper", out_channels=6, first_features=8, first_grid=0.03, num_levels=3,
                        blocks=[1, 1, 1], max_neighbors=[16, 16, 16], deformable=deformable,
                        deform_from_level=0)
        module = KeypointModule(net, partial(torch.optim.SGD, lr=0.01), scheduler=None,
                                keypoint_names="abcdef", image_every_n_epochs=0, pck_cm=[5.0, 10.0],
                                log_cloud=False, scheduler_interval="epoch", refine_radius=0.03, shape_decoder=False, shape_refine=False, shape_fit=False, shape_build_sigma=0.0, shape_fit_peak="local", shape_cameras=False, shape_refine_after_fit=False, shape_refine_hit_first=False,
                                test_mirror=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # self.log outside a Trainer
            total = module.training_step(batch, 0)
        mse = torch.nn.functional.mse_loss(net(pts), batch["target"])
        reg = net.regularizer()
        if deformable:
            assert reg.item() > 0 and total.item() == pytest.approx((mse + reg).item(), rel=1e-5)
        else:
            assert total.item() == pytest.approx(mse.item(), rel=1e-5)
