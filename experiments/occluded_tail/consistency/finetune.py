"""The forty-first (preregistered_2026-12-24.md): fine-tune the bundled PointNet++ with a
keypoint's main cameras dropped, with or without a term that asks for the heat the frozen
network gives the same points when it sees the whole scan.

    python experiments/occluded_tail/consistency/finetune.py LAM OUT.pt [epochs=10]

LAM: the consistency term's weight (0: the control, more training with the occlusion
augmentation). OUT.pt: a bundled-weights file (the bundled model's meta and decoder, the
fine-tuned weights) that semkp.inference.load_model, robustness and the scripts of
experiments/occluded_tail/ read. Per sample: the training split's scan, the paper's
augmentations and target update as `make train` draws them (aug=all), the frozen
network's heat on all its points, then with probability 0.5 one keypoint's 1 or 2 main
cameras dropped (semkp.augment.occlusion.draw_occlusion: what aug=all_occlusion draws),
then `train_points` points drawn. loss = MSE(heat, target) + LAM * MSE(heat, frozen heat).
"""
from __future__ import annotations

import copy
import sys
import time

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from semkp.augment.occlusion import occlusion_rows
from semkp.cli import CONF_DIR
from semkp.data import ScanDataset, datamodule_for_checkpoint, draw_points
from semkp.inference import load_model
from semkp.scan import Scan

BATCH, LR, WEIGHT_DECAY, SEED = 4, 1e-4, 1e-4, 0


def sample(ds: ScanDataset, teacher, epoch: int, index: int, n_points: int):
    """One training sample -> (points (k, 3), target (k, m), the frozen heat (k, m)) tensors;
    the occlusion drawn as aug=all_occlusion would (ds.aug's occlusion entry: prob 0.5, 1 or
    2 cameras, radius 0.10 m), though the dataset itself leaves it off."""
    item = ds[(epoch, index)]   # augmented and target-updated, every point (train_points None)
    pts = torch.from_numpy(item["points"])
    with torch.inference_mode():
        frozen = teacher(pts[None])[0].float()
    rng = np.random.default_rng([SEED, epoch, index, 7])
    scan = Scan(points=item["points"], camera=item["camera"], keypoints=item["keypoints"],
                keypoint_index=item["keypoint_index"], name=item["name"])
    keep = occlusion_rows(scan, rng, ds.aug["occlusion"])
    keep = np.arange(len(pts)) if keep is None else keep
    rows = keep[draw_points(rng, len(keep), n_points)]
    return pts[rows], torch.from_numpy(item["target"][rows]), frozen[rows]


def main(lam: str, out: str, epochs: str = "10") -> None:
    torch.set_num_threads(1)
    torch.manual_seed(SEED)
    lam, epochs = float(lam), int(epochs)
    pred = load_model("pretrained", "cpu", mirror=False)
    teacher = pred.net.eval()
    student = copy.deepcopy(teacher).train()
    for q in teacher.parameters():
        q.requires_grad_(False)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train")
    aug = OmegaConf.to_container(cfg.aug, resolve=True)
    assert not aug["occlusion"]["enabled"], "aug=all is expected (the occlusion is drawn here)"
    files = datamodule_for_checkpoint(cfg.data, pred.meta).files["train"]
    ds = ScanDataset(files, train=True, aug=aug, target=pred.meta["target"], schema=pred.schema,
                     train_points=None, seed=SEED)
    n_points = int(pred.meta["train_points"])
    opt = torch.optim.AdamW(student.parameters(), lr=LR, weight_decay=WEIGHT_DECAY)
    print(f"lam {lam:g}: {len(files)} training scans, {epochs} epochs, batch {BATCH}, "
          f"{n_points} points", flush=True)
    for epoch in range(epochs):
        t0, losses = time.time(), []
        order = np.random.default_rng([SEED, epoch]).permutation(len(ds))
        for b in range(0, len(order) - BATCH + 1, BATCH):
            pts, tgt, frz = map(torch.stack, zip(*(sample(ds, teacher, epoch, int(i), n_points)
                                                  for i in order[b:b + BATCH])))
            heat = student(pts)
            mse = torch.nn.functional.mse_loss(heat, tgt)
            cons = torch.nn.functional.mse_loss(heat, frz)
            loss = mse + lam * cons
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append((mse.item(), cons.item()))
        m = np.mean(losses, 0)
        print(f"epoch {epoch}: target MSE {m[0]:.5f}, consistency MSE {m[1]:.5f}, "
              f"{time.time() - t0:.0f} s", flush=True)
    blob = torch.load(pred.path, map_location="cpu", weights_only=False)
    blob["state_dict"] = {k: v.detach().clone() for k, v in student.state_dict().items()}
    torch.save(blob, out)
    print(f"-> {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
