"""The LightningModule: an injected encoder-decoder, the MSE loss and the metrics.

loss = mean over points and keypoints of (heat_pred - heat_target)^2  (paper, eq. 4)
"""
from __future__ import annotations

import logging

from pathlib import Path
from typing import Callable, Sequence

import math
import random

import lightning as L
import numpy as np
import torch
from torch import nn
from torchmetrics import MeanMetric, MinMetric

from semkp.errors import SemkpError
from semkp.inference.metrics import KeypointError
from semkp.models.mirror import network_heat


def rng_states() -> dict:
    """torch (CPU, CUDA), numpy and Python global RNG states, as plain values and tensors
    (checkpoints load with weights_only=True)."""
    np_state = np.random.get_state()
    out = {"torch": torch.get_rng_state(), "python": _lists(random.getstate()),
           "numpy": {"keys": torch.from_numpy(np_state[1].astype(np.int64)),
                     "pos": int(np_state[2]), "has_gauss": int(np_state[3]),
                     "gauss": float(np_state[4])}}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def set_rng_states(states: dict) -> None:
    torch.set_rng_state(states["torch"])
    random.setstate(_tuples(states["python"]))
    n = states["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"],
                         n["has_gauss"], n["gauss"]))
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])


def _lists(x):
    return [_lists(v) for v in x] if isinstance(x, (tuple, list)) else x


def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, list) else x


class NonFiniteLossError(SemkpError, FloatingPointError):
    """A NaN/inf training loss: the run stops (with a last_good.ckpt, see training_step)."""


log = logging.getLogger("semkp.module")


class KeypointModule(L.LightningModule):
    """Wires `net` ((B,n,3) points -> (B,n,m) heat) to the loss, metrics and optimiser.

    optimizer / scheduler are factories (Hydra `_partial_: true`) taking the parameters
    / the optimiser. `keypoint_names` label the per-keypoint metrics. `meta` (plain
    dict, saved in every checkpoint's hyper-parameters) carries what inference needs
    without the training config: the backbone config, the keypoint schema, the target
    form and the preprocessing (`n_points`); see `semkp.train.checkpoint_meta`.
    """

    def __init__(self, net: nn.Module, optimizer: Callable, *, scheduler: Callable | None,
                 keypoint_names: Sequence[str], image_every_n_epochs: int,
                 pck_cm: Sequence[float], log_cloud: bool, scheduler_interval: str,
                 refine_radius: float, shape_decoder: bool, test_mirror: bool,
                 shape_refine: bool, shape_fit: bool, shape_build_sigma: float, shape_fit_peak: str,
                 shape_cameras: bool, shape_refine_after_fit: bool, shape_refine_hit_first: bool,
                 meta: dict | None = None):
        # The values are conf/model/default.yaml's (and optim/'s); code passes net and meta.
        super().__init__()
        if scheduler_interval not in ("epoch", "step"):
            raise SemkpError(f"model.scheduler_interval = {scheduler_interval!r}: expected "
                             "epoch or step")
        from semkp.shape.heat_fit import check_peak
        check_peak(shape_fit_peak, "model.shape_fit_peak")   # refused now, not when the decoder is fitted after training
        from semkp.shape.fit import check_hit_first
        check_hit_first(shape_refine_after_fit, shape_refine_hit_first,
                        ("model.shape_refine_after_fit", "model.shape_refine_hit_first"))
        # Plain values only: checkpoints load with torch's weights_only=True, which refuses
        # pickled factories, so the optimiser/scheduler factories stay out of hparams.
        keypoint_names, pck_cm = [str(k) for k in keypoint_names], [float(r) for r in pck_cm]
        self.save_hyperparameters(logger=False, ignore=["net", "optimizer", "scheduler"])
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.net = net
        self.names = list(keypoint_names)
        m = len(self.names)
        self.train_loss, self.val_loss, self.test_loss = MeanMetric(), MeanMetric(), MeanMetric()
        self.val_kp = KeypointError(m, pck_cm)
        # the test cohort is scored by both extractions, as semkp.inference.evaluate scores it:
        # test/kp_rmse (argmax, the paper's) and test/refined/kp_rmse (semkp.inference.keypoints)
        self.test_kp = KeypointError(m, pck_cm)
        self.test_kp_refined = KeypointError(m, pck_cm, method="refined", radius=refine_radius)
        # test/shape/*: semkp.shape's decoder, fitted when testing starts (_prepare_decoder)
        self.test_kp_shape = KeypointError(m, pck_cm, method="shape", radius=refine_radius)
        self.val_kp_best = MinMetric()
        # the test cohort's curve per epoch (data.test_curve): never used to pick a model
        self.test_curve_loss = MeanMetric()
        self.test_curve_kp = KeypointError(m, pck_cm)
        self._image_batch = None
        self._resume_best: float | None = None
        self._frozen: list[nn.Module] = []  # freeze=: kept in eval mode (see freeze_parts)
        self._test_perm: list[int] | None = None  # set by on_test_start (test_mirror)

    def freeze_parts(self, modules: Sequence[nn.Module]) -> None:
        """Keep `modules` (parts of the net, semkp.finetune.parts_to_freeze) fixed: no
        gradient, out of the optimiser, and in eval mode whatever train() is called
        with, so their BatchNorm statistics stay those of the weights' own data."""
        for m in modules:
            m.requires_grad_(False)
            m.eval()
        self._frozen += list(modules)

    def train(self, mode: bool = True):
        super().train(mode)
        for m in self._frozen:
            m.eval()
        return self

    def forward(self, points: torch.Tensor, nbrs: dict | None = None) -> torch.Tensor:
        return self.net(points, nbrs)

    def _step(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        heat = self.net(batch["points"], batch.get("nbrs") or None)
        return heat, nn.functional.mse_loss(heat, batch["target"])

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        heat, loss = self._step(batch)
        if not torch.isfinite(loss):
            saved = self._save_last_good()
            raise NonFiniteLossError(
                f"non-finite training loss ({loss.item()}) at epoch {self.current_epoch}, "
                f"batch {batch_idx} (scans {batch.get('name')}); {saved}; lower the learning "
                f"rate or check those scans")
        self.train_loss(loss.detach(), weight=batch["points"].shape[0])
        self.log("train/loss", self.train_loss, on_step=False, on_epoch=True, prog_bar=True,
                 batch_size=batch["points"].shape[0])
        return loss + self._regularizer(batch["points"].shape[0])

    def _regularizer(self, batch_size: int) -> torch.Tensor | float:
        """A backbone's own training loss term (KPConv's deformable-kernel fitting and
        repulsion losses, Thomas et al. 2019); 0 for backbones without one. Logged apart
        so train/loss stays the paper's MSE."""
        reg = getattr(self.net, "regularizer", None)
        if reg is None:
            return 0.0
        r = reg()
        if not r.requires_grad:  # rigid kernels: nothing to fit
            return 0.0
        self.log("train/regularizer", r.detach(), on_step=False, on_epoch=True,
                 batch_size=batch_size)
        return r

    def _save_last_good(self) -> str:
        """Checkpoint the state before this step (the weights the non-finite loss came
        from are still finite: nothing was stepped yet) as CHECKPOINTS/last_good.ckpt;
        returns a phrase for the error message."""
        trainer = self.trainer
        if not all(torch.isfinite(p).all() for p in self.parameters()):
            return ("the weights are already non-finite, so no checkpoint was written "
                    "(checkpoints/last.ckpt holds the last finished epoch)")
        from semkp.callbacks import find_callback
        ckpt_cb = find_callback(trainer)
        folder = Path(getattr(ckpt_cb, "dirpath", None) or Path(trainer.default_root_dir) / "checkpoints")
        rank = trainer.global_rank
        path = folder / ("last_good.ckpt" if rank == 0 else f"last_good-rank{rank}.ckpt")
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if trainer.world_size == 1:
                trainer.save_checkpoint(path)
            else:  # save_checkpoint is collective; only this rank saw the bad loss
                from semkp.io import atomic_path
                ckpt = trainer._checkpoint_connector.dump_checkpoint(weights_only=False)
                with atomic_path(path) as tmp:
                    torch.save(ckpt, tmp)
        except Exception as e:  # pragma: no cover - report the loss, not the save
            return f"the last good state could not be saved ({type(e).__name__}: {e})"
        return f"the last good state (before this step) is in {path}"

    def _record_data_meta(self) -> None:
        # The data module owns what the scans are: the meta's n_points (what inference
        # subsamples scans to) is the training scans' point count it read, and
        # train_points what it draws per training scan; not values copied from a config.
        meta = self.hparams.get("meta")
        dm = getattr(self.trainer, "datamodule", None)
        if not isinstance(meta, dict) or dm is None:
            return
        if getattr(dm, "n_points", None):
            meta["n_points"] = int(dm.n_points)
        if hasattr(dm, "train_points"):
            meta["train_points"] = dm.train_points

    def on_fit_start(self) -> None:
        self._record_data_meta()

    def on_test_start(self) -> None:
        self._record_data_meta()
        self._test_perm = self._flip_permutation() if self.hparams.test_mirror else None
        self._prepare_decoder()

    def _flip_permutation(self) -> list[int] | None:
        """The schema's flip permutation (the meta's, else the data module's; None when
        neither is known: then the test metrics are of the single pass)."""
        meta = self.hparams.get("meta")
        perm = ((meta or {}).get("keypoints") or {}).get("flip_permutation") if isinstance(meta, dict) else None
        if perm is None:
            schema = getattr(getattr(self.trainer, "datamodule", None), "schema", None)
            perm = getattr(schema, "flip_permutation", None)
        return None if perm is None else [int(i) for i in perm]

    def _prepare_decoder(self) -> None:
        """The keypoint shape decoder of test/shape/*: the meta's (a checkpoint that
        carries one), else, with `shape_decoder` on, fitted now on the training split's
        annotations, its weight chosen on the validation split with the weights being
        tested (Lightning has loaded the best checkpoint), and put into the meta, which
        semkp.train then writes into the checkpoint files."""
        from semkp.shape import ShapeDecoder
        meta = self.hparams.get("meta")
        self.test_kp_shape.decoder = None
        if not isinstance(meta, dict):
            return
        if meta.get("shape_decoder"):
            self.test_kp_shape.decoder = ShapeDecoder.from_meta(meta["shape_decoder"])
            return
        dm = getattr(self.trainer, "datamodule", None)
        files = getattr(dm, "files", None) or {}
        if not self.hparams.shape_decoder or not files.get("train") or not files.get("val"):
            return  # switched off, or no validation split to choose its weight on
        from semkp.shape.settings import DecoderSettings
        from semkp.shape.fit import configurations_of, fit_decoder
        from semkp.shape.model import check_build_sigma
        try:
            base = DecoderSettings(heat_fit_peak=str(self.hparams.shape_fit_peak))
            decoder, report = fit_decoder(self.net, configurations_of(files["train"]), dm.eval_loader("val"),
                                          dm.schema.flip_permutation, self.device, base=base,
                                          mirror=self._test_perm is not None,
                                          refine=bool(self.hparams.shape_refine),
                                          heat_fit=bool(self.hparams.shape_fit),
                                          cameras=bool(self.hparams.shape_cameras),
                                          refine_after_fit=bool(self.hparams.shape_refine_after_fit),
                                          refine_hit_first=bool(self.hparams.shape_refine_hit_first),
                                          build_sigma=check_build_sigma(self.hparams.shape_build_sigma))
        except SemkpError as e:  # e.g. too few training scans: test without test/shape/*
            log.warning("no keypoint shape decoder: %s", e)
            return
        meta["shape_decoder"] = decoder.to_meta()
        meta["shape_decoder_fit"] = report
        self.test_kp_shape.decoder = decoder

    def on_train_start(self) -> None:
        self.val_kp_best.reset()  # the sanity check must not count as an epoch
        if self._resume_best is not None and math.isfinite(self._resume_best):
            self.val_kp_best(torch.tensor(self._resume_best, device=self.device))
        self._resume_best = None

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["semkp_rng_states"] = rng_states()
        checkpoint["semkp_val_kp_rmse_best"] = float(self.val_kp_best.min_value)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        # Lightning keeps neither the global RNGs (the head's dropout and the loaders'
        # base seeds draw from torch's) nor torchmetrics states, so a resumed run would
        # differ from an uninterrupted one. Restored here, before the first training
        # loader is made (the sanity check Lightning runs next isolates the RNGs).
        if checkpoint.get("semkp_rng_states") is not None:
            set_rng_states(checkpoint["semkp_rng_states"])
        self._resume_best = checkpoint.get("semkp_val_kp_rmse_best")

    def validation_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> None:
        heat, loss = self._step(batch)
        b = batch["points"].shape[0]
        if batch.get("cohort") == "test_curve":  # the batch says which cohort it holds
            self.test_curve_loss(loss, weight=b)
            self.test_curve_kp.update(heat, batch["points"], batch["keypoints"])
            self.log("test_curve/loss", self.test_curve_loss, on_step=False, on_epoch=True,
                     batch_size=b, add_dataloader_idx=False)
            return
        self.val_loss(loss, weight=b)
        self.val_kp.update(heat, batch["points"], batch["keypoints"])
        self.log("val/loss", self.val_loss, on_step=False, on_epoch=True, prog_bar=True, batch_size=b,
                 add_dataloader_idx=False)
        if batch_idx == 0:
            self._image_batch = (batch, heat.detach())

    def on_validation_epoch_end(self) -> None:
        if self.test_curve_kp.update_called:
            res = self.test_curve_kp.compute()
            self.test_curve_kp.reset()
            self.log("test_curve/kp_rmse", res["kp_rmse"])
        res = self._log_keypoint_metrics("val", self.val_kp)
        self.val_kp_best(res["kp_rmse"])
        self.log("val/kp_rmse_best", self.val_kp_best.compute(), sync_dist=False, prog_bar=True)
        self._log_loss_chart()
        self._log_heat_image()

    def test_step(self, batch: dict, batch_idx: int) -> None:
        # the heat (its loss, its keypoints) as inference has it: mirror-averaged (test_mirror)
        heat = network_heat(self.net, batch["points"], batch.get("nbrs") or None, self._test_perm,
                            mirror=self._test_perm is not None)
        loss = nn.functional.mse_loss(heat, batch["target"])
        b = batch["points"].shape[0]
        self.test_loss(loss, weight=b)
        self.test_kp.update(heat, batch["points"], batch["keypoints"])
        self.test_kp_refined.update(heat, batch["points"], batch["keypoints"])
        if self.test_kp_shape.decoder is not None:
            self.test_kp_shape.update(heat, batch["points"], batch["keypoints"], batch.get("camera"))
        self.log("test/loss", self.test_loss, on_step=False, on_epoch=True, batch_size=b)

    def on_test_epoch_end(self) -> None:
        self._log_keypoint_metrics("test", self.test_kp)
        self._log_keypoint_metrics("test/refined", self.test_kp_refined)
        if self.test_kp_shape.update_called:
            self._log_keypoint_metrics("test/shape", self.test_kp_shape)

    def _log_keypoint_metrics(self, stage: str, metric: KeypointError) -> dict:
        res = metric.compute()
        metric.reset()
        for key, value in res.items():
            if key.startswith("kp_rmse_") and self.names:
                key = f"kp_rmse/{self.names[int(key.rsplit('_', 1)[1])]}"
            self.log(f"{stage}/{key}", value, prog_bar=key == "kp_rmse" and stage.count("/") == 0)
        return res

    def _log_loss_chart(self) -> None:
        """train and val loss on one TensorBoard chart, as in the paper's figure."""
        tb = self._tensorboard()
        metrics = self.trainer.callback_metrics
        if tb is None or self.trainer.sanity_checking or "val/loss" not in metrics:
            return
        scalars = {"val": float(metrics["val/loss"])}
        if "train/loss" in metrics:
            scalars["train"] = float(metrics["train/loss"])
        tb.add_scalars("loss", scalars, self.current_epoch)

    def _log_heat_image(self) -> None:
        every = self.hparams.image_every_n_epochs
        tb = self._tensorboard()
        last = self.current_epoch + 1 >= (self.trainer.max_epochs or 0)
        if (tb is None or not every or self._image_batch is None or self.trainer.sanity_checking
                or (self.current_epoch % every and not last)):
            return
        from semkp.viz import add_tensorboard_cloud, heat_figure
        batch, heat = self._image_batch
        points, pred = batch["points"][0].cpu().numpy(), heat[0].float().cpu().numpy()
        fig = heat_figure(points, batch["target"][0].cpu().numpy(), pred,
                          batch["keypoints"][0].cpu().numpy(),
                          title=f"{batch['name'][0]}, epoch {self.current_epoch}")
        tb.add_figure("val/heat", fig, self.current_epoch)
        if self.hparams.log_cloud:  # rotatable 3-D view in TensorBoard's MESHES tab
            add_tensorboard_cloud(tb, "val/heat_cloud", points, pred, self.current_epoch)
        self._image_batch = None

    def _tensorboard(self):
        if self.trainer.global_rank != 0:
            return None
        for lg in self.loggers:
            if isinstance(lg, L.pytorch.loggers.TensorBoardLogger):
                return lg.experiment
        return None

    def configure_optimizers(self):
        # frozen parameters (freeze=) stay out: no weight decay or momentum moves them
        opt = self.optimizer_factory(params=[p for p in self.parameters() if p.requires_grad])
        if self.scheduler_factory is None:
            return opt
        # interval "step": the schedule's T_max counts optimiser steps (experiment=
        # finetune_study trains every set size for the same number of steps)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(optimizer=opt),
                                                     "interval": self.hparams.scheduler_interval}}
