"""Mirror test-time augmentation (semkp.models.mirror): the mirrored cloud by hand,
the averaged heat of a network whose answer is known, the off switch, and the
transfer benchmark keeping mirrored and single-pass scores apart."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from semkp.errors import SemkpError
from semkp.models.mirror import mirror_points, network_heat


class XNet(torch.nn.Module):
    """heat channels (x, 2x, z) of each point: a network whose answer is written down."""

    def forward(self, points, nbrs=None):
        x, z = points[..., 0], points[..., 2]
        return torch.stack([x, 2 * x, z], dim=-1)


def test_mirror_points_by_hand():
    pts = torch.tensor([[[0.0, 5.0, 1.0], [2.0, 6.0, 2.0], [4.0, 7.0, 3.0]],
                        [[1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]])
    m = mirror_points(pts)
    # each cloud about its own mean x (2 and 1): x -> 2 * mean - x; y, z unchanged
    assert torch.equal(m[0], torch.tensor([[4.0, 5.0, 1.0], [2.0, 6.0, 2.0], [0.0, 7.0, 3.0]]))
    assert torch.equal(m[1], torch.tensor([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [3.0, 0.0, 0.0]]))
    assert torch.equal(mirror_points(m), pts)  # an involution
    assert torch.equal(pts[0, 0], torch.tensor([0.0, 5.0, 1.0]))  # the input is left alone


def test_network_heat_averages_the_relabelled_mirrored_pass():
    pts = torch.tensor([[[0.0, 0.0, 1.0], [1.0, 0.0, 2.0], [5.0, 0.0, 3.0]]])  # mean x 2
    perm = [1, 0, 2]  # channels 0 and 1 are a left/right pair, 2 is on the midline
    h = network_heat(XNet(), pts, None, perm, mirror=True)
    x, z = pts[0, :, 0], pts[0, :, 2]
    xm = 4.0 - x
    # channel 0 of this scan is channel perm[0] = 1 of the mirrored one (2 x'), and so on
    want = torch.stack([(x + 2 * xm) / 2, (2 * x + xm) / 2, z], dim=-1)
    assert torch.allclose(h[0], want)
    # off, or without a permutation: the single pass, bit for bit
    assert torch.equal(network_heat(XNet(), pts, None, perm, mirror=False), XNet()(pts))
    assert torch.equal(network_heat(XNet(), pts, None, None, mirror=True), XNet()(pts))


def test_a_mirror_symmetric_answer_is_unchanged():
    """A network whose heat is already mirror-equivariant: averaging changes nothing."""
    class Sym(torch.nn.Module):
        def forward(self, points, nbrs=None):
            c = points[..., 0].mean(-1, keepdim=True)
            d = points[..., 0] - c
            return torch.stack([torch.exp(-(d + 1) ** 2), torch.exp(-(d - 1) ** 2)], -1)

    pts = torch.randn(2, 50, 3, generator=torch.Generator().manual_seed(0))
    single = Sym()(pts)
    assert torch.allclose(network_heat(Sym(), pts, None, [1, 0], True), single, atol=1e-6)


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_predict import make_tiny_checkpoint
    return make_tiny_checkpoint(tmp_path_factory)


def test_the_predictor_decodes_the_averaged_heat(tiny_ckpt):
    from semkp.inference import load_model
    from semkp.inference.keypoints import extract_keypoints
    on, off = load_model(tiny_ckpt["ckpt"]), load_model(tiny_ckpt["ckpt"], mirror=False)
    assert on.mirror and not off.mirror
    pts = (np.random.default_rng(3).normal(size=(400, 3)) * [0.3, 0.7, 0.3]).astype(np.float32)
    x = torch.from_numpy(pts)[None]
    with torch.inference_mode():
        single = off.net(x, None)
        perm = torch.as_tensor(on.schema.flip_permutation)
        both = 0.5 * (single + on.net(mirror_points(x), None)[..., perm])
    a, b = on.predict(pts, "refined"), off.predict(pts, "refined")
    assert np.allclose(a["heat"], both[0].numpy(), atol=1e-6)
    assert np.array_equal(b["heat"], single[0].numpy())
    want = extract_keypoints(both, x, "refined")[0].numpy()
    assert np.allclose(a["keypoints"], want, atol=1e-6)


def test_transfer_keeps_mirrored_and_single_pass_scores_apart():
    from semkp.transfer.run import main, raw_key
    folders = {"in_distribution": Path("/cache/abc/test/preprocessed_data")}
    on = json.loads(raw_key(SimpleNamespace(path=None, mirror=True), folders))
    off = json.loads(raw_key(SimpleNamespace(path=None, mirror=False), folders))
    assert on["mirror"] is True and "mirror" not in off  # earlier raws (single pass) keep their key
    assert {k: v for k, v in on.items() if k != "mirror"} == off
    assert main(["ckpt=x.ckpt", "mirror=perhaps"]) == 1  # one line, exit 1


def test_the_transfer_flag_is_checked():
    from semkp.transfer.run import _bool
    assert _bool("true", "mirror") and not _bool("False", "mirror")
    with pytest.raises(SemkpError, match="mirror=maybe: expected true or false"):
        _bool("maybe", "mirror")


def test_predict_says_which_heat_it_decoded(tiny_ckpt, tmp_path):
    from semkp.inference.predict import predict_path
    scan = sorted((tiny_ckpt["root"] / "test").rglob("*.npz"))[0]
    for mirror in (True, False):
        out = tmp_path / str(mirror)
        s = predict_path(tiny_ckpt["ckpt"], scan, out, progress=False, log=lambda s: None,
                         png=False, mirror=mirror)
        assert s.done == 1
        info = json.loads(next(out.glob("*.json")).read_text())
        assert info["mirror"] is mirror
