"""`semkp.train init_from=CKPT|pretrained freeze=...` (semkp.finetune) on the tiny data."""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from semkp import io
from semkp.cli import CONF_DIR
from semkp.errors import SemkpError
from semkp.inference import load_model
from semkp.train import build_network, train
from tests.test_predict import TINY_TRAIN, make_tiny_checkpoint

#: The tiny checkpoint's keypoints without hip and neck: another schema size.
LEGS = ["keypoints.names=[right_rear_leg,right_front_leg,left_front_leg,left_rear_leg]",
        "keypoints.flip_permutation=[3,2,1,0]"]
LEG_COLUMNS = [0, 1, 4, 5]  # of the cattle schema


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


def _cfg(tiny, out, *overrides):
    base = TINY_TRAIN
    if "backbone=kpconv" in overrides:  # TINY_TRAIN's PointNet++ sizes do not apply
        base = [o for o in TINY_TRAIN if not o.startswith("backbone")]
    cache = [f"data.source.cache_dir={tiny['cache']}"]
    if "data=folder" in overrides:  # no generator, no cache
        base, cache = [o for o in base if not o.startswith("synthetic@")], []
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=[*base, *cache, f"paths.output_dir={out}", *overrides])


def _scan_points(tiny) -> torch.Tensor:
    scan = io.read_npz(tiny["root"] / "test" / io.PREPROCESSED / "test_0000.npz")
    return torch.from_numpy(scan.points)[None]


@torch.inference_mode()
def _heat(net, x):
    return net.eval()(x, None)


# ----------------------------------------------------------------------------- same weights
def test_first_forward_after_init_from_equals_the_source_checkpoints(tiny, tmp_path):
    net, report, frozen = build_network(_cfg(tiny, tmp_path, f"init_from={tiny['last']}"))
    x = _scan_points(tiny)
    assert torch.equal(_heat(net, x), _heat(load_model(tiny["last"]).net, x))
    assert report.new_head is None and not report.pretrained and frozen == []
    assert report.loaded == sorted(net.state_dict())  # every tensor, BatchNorm statistics too


def test_init_from_starts_optimiser_schedule_and_epochs_afresh(tiny, tmp_path):
    source = torch.load(tiny["last"], map_location="cpu", weights_only=True)
    assert source["epoch"] == 1  # the tiny run trained 2 epochs
    metrics = train(_cfg(tiny, tmp_path, f"init_from={tiny['last']}", "trainer.max_epochs=1",
                         "test=false"))
    assert math.isfinite(metrics["train/loss"])
    new = torch.load(tmp_path / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    steps = source["global_step"] // 2  # one epoch of the same data
    assert new["epoch"] == 0 and new["global_step"] == steps
    adam = new["optimizer_states"][0]["state"]
    assert adam and all(int(s["step"]) == steps for s in adam.values())  # not the source's + steps
    assert new["lr_schedulers"][0]["last_epoch"] == 1  # cosine from its own start
    assert new["lr_schedulers"][0]["T_max"] == 1
    init = new["hyper_parameters"]["meta"]["init_from"]
    assert init == {"checkpoint": str(tiny["last"]), "pretrained": False,
                    "loaded_tensors": len(source["state_dict"]), "new_head": None, "frozen": []}
    moved = [k for k, v in new["state_dict"].items() if v.is_floating_point()
             and not torch.equal(v, source["state_dict"][k])]
    assert moved  # it trained from there


# ----------------------------------------------------------------------------- refusals
def test_a_backbone_that_differs_is_refused_in_one_line_naming_the_key(tiny, tmp_path):
    path = tiny["last"]
    with pytest.raises(SemkpError) as e:
        build_network(_cfg(tiny, tmp_path, f"init_from={path}", "backbone.width=0.5"))
    assert str(e.value) == (f"{path}: init_from: backbone.width is 0.25 in the checkpoint but 0.5 "
                            "in this run; the weights fit only their own network: set "
                            "backbone.width=0.25")
    with pytest.raises(SemkpError) as e:
        build_network(_cfg(tiny, tmp_path, f"init_from={path}", "backbone.npoint=[512,64,16,8]"))
    assert "backbone.npoint is [256,64,16,8] in the checkpoint but [512,64,16,8]" in str(e.value)
    with pytest.raises(SemkpError) as e:
        build_network(_cfg(tiny, tmp_path, f"init_from={path}", "backbone=kpconv",
                           "backbone.first_features=8"))
    assert str(e.value).startswith(f"{path}: init_from: the checkpoint is a PointNet2 ")
    assert "this run builds a KPConvNet" in str(e.value)
    assert "\n" not in str(e.value)
    # what changes no weight may differ: the dropout rate, the search's threads
    net, _, _ = build_network(_cfg(tiny, tmp_path, f"init_from={path}", "backbone.dropout=0.1",
                                   "backbone.workers=2"))
    x = _scan_points(tiny)
    assert torch.equal(_heat(net, x), _heat(load_model(path).net, x))


def test_bad_init_from_files_are_one_line_each(tiny, tmp_path, monkeypatch):
    (tmp_path / "garbage.ckpt").write_bytes(b"not a checkpoint")
    cases = {tmp_path / "missing.ckpt": "checkpoint not found",
             tmp_path / "garbage.ckpt": "not a readable PyTorch checkpoint"}
    for path, problem in cases.items():
        with pytest.raises(SemkpError) as e:
            build_network(_cfg(tiny, tmp_path, f"init_from={path}"))
        assert str(e.value).startswith(f"{path}: {problem}") and "\n" not in str(e.value)
    import semkp.pretrained
    monkeypatch.setattr(semkp.pretrained, "WEIGHTS", tmp_path / "none" / "model.pt")
    with pytest.raises(SemkpError) as e:
        build_network(_cfg(tiny, tmp_path, "init_from=pretrained"))
    assert str(e.value).startswith(f"{tmp_path / 'none' / 'model.pt'}: no bundled pretrained model")


def test_freeze_needs_init_from_and_a_part_the_backbone_names(tiny, tmp_path):
    with pytest.raises(SemkpError, match="freeze=encoder needs init_from="):
        build_network(_cfg(tiny, tmp_path, "freeze=encoder"))
    with pytest.raises(SemkpError, match="freeze=wings: PointNet2 has the parts encoder, decoder, head"):
        build_network(_cfg(tiny, tmp_path, f"init_from={tiny['last']}", "freeze=wings"))


# ----------------------------------------------------------------------------- other schema
def _leg_folder(tiny, root):
    """The tiny data set's scans with the four leg tops only, as data=folder cohorts."""
    for cohort in ("train", "test"):
        for f in sorted((tiny["root"] / cohort / io.PREPROCESSED).glob("*.npz")):
            scan = io.read_npz(f)
            with np.load(f) as z:
                gaussian = z["gaussian_distance"][:, LEG_COLUMNS]
            legs = scan.replace(keypoint_index=scan.keypoint_index[LEG_COLUMNS],
                                keypoints=scan.keypoints[LEG_COLUMNS],
                                geodesic=scan.geodesic[:, LEG_COLUMNS])
            io.write_npz(root / cohort / f.name, legs, gaussian)
    return root


def test_another_schema_size_gets_a_new_head_trains_and_freeze_keeps_the_encoder(tiny, tmp_path, caplog):
    root = _leg_folder(tiny, tmp_path / "legs")
    cfg = _cfg(tiny, tmp_path / "run", "data=folder", f"data.source.root={root}", *LEGS,
               f"init_from={tiny['last']}", "freeze=encoder", "trainer.max_epochs=1")
    source = torch.load(tiny["last"], map_location="cpu", weights_only=True)["state_dict"]
    source = {k[len("net."):]: v for k, v in source.items()}
    with caplog.at_level(logging.INFO, logger="semkp.train"):
        net, report, frozen = build_network(cfg)
    own = net.state_dict()
    assert own["head.2.weight"].shape == (4, source["head.2.weight"].shape[1])
    assert own["head.2.bias"].shape == (4,) and source["head.2.bias"].shape == (6,)
    assert all(torch.equal(v, source[k]) for k, v in own.items() if not k.startswith("head.2."))
    assert report.new_head == "head.2 (6 -> 4 keypoints)" and report.frozen == ["encoder"]
    assert frozen == list(net.sa)
    log = caplog.text
    assert f"init_from: {len(own) - 2} weight tensors" in log and str(tiny["last"]) in log
    assert "new output layer head.2 (6 -> 4 keypoints), freshly initialised" in log
    assert "freeze: encoder of PointNet2" in log

    metrics = train(cfg)
    assert math.isfinite(metrics["train/loss"]) and math.isfinite(metrics["test/kp_rmse"])
    ckpt = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu",
                      weights_only=True)
    after = {k[len("net."):]: v for k, v in ckpt["state_dict"].items()}
    assert after["head.2.weight"].shape == (4, source["head.2.weight"].shape[1])
    assert ckpt["hyper_parameters"]["meta"]["keypoints"]["names"][3] == "left_rear_leg"
    # frozen: the encoder's weights and BatchNorm statistics are the source's; the rest moved
    assert all(torch.equal(after[k], source[k]) for k in after if k.startswith("sa."))
    assert any(not torch.equal(after[k], source[k]) for k in after
               if k.startswith("fp.") and after[k].is_floating_point())
    assert len(ckpt["optimizer_states"][0]["param_groups"][0]["params"]) == \
        sum(1 for n, p in net.named_parameters() if not n.startswith("sa."))
    predictor = load_model(tmp_path / "run" / "checkpoints" / "last.ckpt")
    assert predictor.schema.m == 4


def test_a_resumed_init_from_run_continues_from_its_own_checkpoint(tiny, tmp_path, caplog):
    first = _cfg(tiny, tmp_path, f"init_from={tiny['last']}", "trainer.max_epochs=1", "test=false")
    train(first)
    with caplog.at_level(logging.INFO, logger="semkp.train"):
        train(_cfg(tiny, tmp_path, f"init_from={tiny['last']}", "trainer.max_epochs=2", "test=false",
                   "ckpt_path=last"))
    assert "not loaded, the run resumes from its own checkpoint" in caplog.text
    last = torch.load(tmp_path / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert last["epoch"] == 1
    assert last["hyper_parameters"]["meta"]["init_from"]["checkpoint"] == str(tiny["last"])
