"""The LightningModule: an injected encoder-decoder, the MSE loss and the metrics.

loss = mean over points and keypoints of (heat_pred - heat_target)^2  (paper, eq. 4)
"""
from __future__ import annotations

from typing import Callable, Sequence

import lightning as L
import torch
from torch import nn
from torchmetrics import MeanMetric, MinMetric

from semkp.metrics import KeypointError


class KeypointModule(L.LightningModule):
    """Wires `net` ((B,n,3) points -> (B,n,m) heat) to the loss, metrics and optimiser.

    optimizer / scheduler are factories (Hydra `_partial_: true`) taking the parameters
    / the optimiser. `keypoint_names` label the per-keypoint metrics. `meta` (plain
    dict, saved in every checkpoint's hyper-parameters) carries what inference needs
    without the training config: the backbone config, the keypoint schema, the target
    form and the preprocessing (`n_points`); see `semkp.train.checkpoint_meta`.
    """

    def __init__(self, net: nn.Module, optimizer: Callable, scheduler: Callable | None = None,
                 keypoint_names: Sequence[str] = (), image_every_n_epochs: int = 5,
                 pck_cm: Sequence[float] = (5.0, 10.0), meta: dict | None = None,
                 log_cloud: bool = True):
        super().__init__()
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
        self.test_kp = KeypointError(m, pck_cm)
        self.val_kp_best = MinMetric()
        self._image_batch = None

    def forward(self, points: torch.Tensor, nbrs: dict | None = None) -> torch.Tensor:
        return self.net(points, nbrs)

    def _step(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        heat = self.net(batch["points"], batch.get("nbrs") or None)
        return heat, nn.functional.mse_loss(heat, batch["target"])

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        heat, loss = self._step(batch)
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"non-finite training loss ({loss.item()}) at epoch {self.current_epoch}, "
                f"batch {batch_idx} (scans {batch.get('name')}); lower the learning rate")
        self.train_loss(loss.detach(), weight=batch["points"].shape[0])
        self.log("train/loss", self.train_loss, on_step=False, on_epoch=True, prog_bar=True,
                 batch_size=batch["points"].shape[0])
        return loss

    def on_train_start(self) -> None:
        self.val_kp_best.reset()  # the sanity check must not count as an epoch

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        heat, loss = self._step(batch)
        b = batch["points"].shape[0]
        self.val_loss(loss, weight=b)
        self.val_kp.update(heat, batch["points"], batch["keypoints"])
        self.log("val/loss", self.val_loss, on_step=False, on_epoch=True, prog_bar=True, batch_size=b)
        if batch_idx == 0:
            self._image_batch = (batch, heat.detach())

    def on_validation_epoch_end(self) -> None:
        res = self._log_keypoint_metrics("val", self.val_kp)
        self.val_kp_best(res["kp_rmse"])
        self.log("val/kp_rmse_best", self.val_kp_best.compute(), sync_dist=False, prog_bar=True)
        self._log_loss_chart()
        self._log_heat_image()

    def test_step(self, batch: dict, batch_idx: int) -> None:
        heat, loss = self._step(batch)
        b = batch["points"].shape[0]
        self.test_loss(loss, weight=b)
        self.test_kp.update(heat, batch["points"], batch["keypoints"])
        self.log("test/loss", self.test_loss, on_step=False, on_epoch=True, batch_size=b)

    def on_test_epoch_end(self) -> None:
        self._log_keypoint_metrics("test", self.test_kp)

    def predict_step(self, batch: dict, batch_idx: int) -> dict:
        heat = self.net(batch["points"], batch.get("nbrs") or None)
        return {"heat": heat, "name": batch.get("name")}

    def _log_keypoint_metrics(self, stage: str, metric: KeypointError) -> dict:
        res = metric.compute()
        metric.reset()
        for key, value in res.items():
            if key.startswith("kp_rmse_") and self.names:
                key = f"kp_rmse/{self.names[int(key.rsplit('_', 1)[1])]}"
            self.log(f"{stage}/{key}", value, prog_bar=key == "kp_rmse")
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
        opt = self.optimizer_factory(params=self.parameters())
        if self.scheduler_factory is None:
            return opt
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(optimizer=opt),
                                                     "interval": "epoch"}}
