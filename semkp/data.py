"""Scans to batches: Dataset, sampler, collate and the LightningDataModule.

    files -> split (train / val / test) -> ScanDataset (read lazily, augment on train)
          -> EpochSampler (yields (epoch, index)) -> Collate (stack + backbone precompute)

Reproducibility: a training sample's randomness (augmentation parameters and the point
draw) comes from `np.random.default_rng([seed, epoch, index])`, where `index` is the
scan's place in the training list and `epoch` travels WITH the index: the sampler yields
`(epoch, index)` pairs. So the result does not depend on which worker loads the sample,
on num_workers, on persistent workers or on DDP sharding (Lightning calls the sampler's
`set_epoch`, also through its DistributedSamplerWrapper), and a resumed run redraws the
same augmentations for the same epoch.

Batches (docs/CONTRACTS.md): dict with points (B,n,3) f32, target (B,n,m) f32,
keypoints (B,m,3) f32, keypoint_index (B,m) i64, camera (B,n) i64, name list[str] and
nbrs (the backbone's precompute dict, or None when no precompute is injected).
"""
from __future__ import annotations

import multiprocessing
from pathlib import Path
from typing import Callable, Iterator, Mapping, Sequence

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from semkp import io
from semkp.augment import augment, check_config, compute_targets
from semkp.augment.cloud_end import augment_cloud_end
from semkp.augment.occlusion import augment_occlusion
from semkp.errors import SemkpError
from semkp.memory import keep_freed_memory
from semkp.scan import CATTLE, KeypointSchema, Scan


# ----------------------------------------------------------------------------- files
def find_scans(folder: str | Path) -> list[Path]:
    """The preprocessed scans of one cohort folder, sorted by name.

    `folder/preprocessed_data/*.npz` (the original layout) or `folder/*.npz`.
    """
    folder = Path(folder).expanduser()
    if not folder.is_dir():
        raise SemkpError("data folder not found", folder)
    sub = folder / io.PREPROCESSED
    files = sorted(f for f in (sub if sub.is_dir() else folder).glob("*.npz")
                   if not io.is_temp_or_hidden(f))  # a killed writer's .NAME.PID.tmp.npz
    if not files:
        hint = (f"; run `python -m semkp.preprocess root={folder}` first"
                if (folder / io.CLOUDS).is_dir() else "")
        raise SemkpError(f"no preprocessed scans (*.npz) in {folder} or {sub}{hint}", folder)
    return files


def check_keypoint_count(files: Sequence[Path], m: int) -> list[int]:
    """Raise SemkpError naming the first scan whose keypoint count is not m, or that is
    truncated, corrupt or inconsistent (arrays of different lengths). Reads only each
    npz's array headers (`io.npz_shapes`), so it is cheap before training. Returns
    each scan's point count."""
    counts = []
    for f in files:
        shapes = io.npz_shapes(f)
        k = int(np.prod(shapes["indexes"]))
        if k != m:
            raise SemkpError(f"scan has {k} keypoints, the keypoint schema has {m}", f)
        counts.append(int(shapes["vertices"][0]))
    return counts


def split_cohort(files: Sequence[Path], n_train: int | None, val_fraction: float, seed: int,
                 where: str = "training cohort") -> tuple[list[Path], list[Path]]:
    """(train, val) from one cohort: a seeded permutation; the first round(val_fraction
    * N) scans (at least 1 if val_fraction > 0) are validation, the next n_train (all if
    None) training. One permutation for every n_train, so smaller training sets are
    subsets of larger ones and the validation set does not change with n_train."""
    files = list(files)
    N = len(files)
    if not 0 <= val_fraction < 1:
        raise SemkpError(f"split.val_fraction = {val_fraction}: expected a number in [0, 1)")
    perm = np.random.default_rng([seed, 0]).permutation(N)
    n_val = 0 if val_fraction == 0 else max(1, int(round(val_fraction * N)))
    rest = perm[n_val:]
    if n_train is not None:
        if n_train < 1:
            raise SemkpError(f"split.n_train = {n_train}: expected a positive number or null")
        if n_train > rest.size:
            raise SemkpError(f"split asks for {n_train} training scans, but the {where} has "
                             f"{N} scans and {rest.size} are left after holding out {n_val} "
                             f"for validation")
        rest = rest[:n_train]
    if rest.size == 0:
        raise SemkpError(f"no training scans left: the {where} has {N} scan(s) and "
                         f"{n_val} are held out for validation")
    pick = lambda idx: sorted(files[i] for i in idx)  # sorted: the index seeds augmentation
    return pick(rest), pick(perm[:n_val])


# ----------------------------------------------------------------------------- dataset
def draw_points(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """k row indices out of n: without replacement if n >= k, else all n rows plus k - n
    drawn again at random (padding by repetition). (k,) int64."""
    if n == 0:
        raise SemkpError("cannot draw points from an empty scan")
    if n >= k:
        return rng.choice(n, size=k, replace=False)
    return np.concatenate([rng.permutation(n), rng.integers(0, n, k - n)])


class ScanDataset(Dataset):
    """Preprocessed scans of a list of npz files, read lazily (one file per item).

    train=True: augment (aug config, semkp.augment) and then draw `train_points` points.
    Why a fixed number of points: camera dropout leaves a different number of points in
    every scan, and the backbones take dense (B, n, 3) tensors; drawing the same number
    from each augmented scan keeps batches dense without padding masks in every op (a
    packed layout would need offsets in each backbone), weighs every scan the same in
    the MSE, and is the same kind of random subset as preprocessing's downsampling, so
    the spacing stays uniform. The default (16384 of 20000) is below the point count
    left after the usual one or two dropped cameras, so padding by repetition (duplicate
    points: zero-distance neighbours) is rare.
    train=False (validation, test): every point, no augmentation.

    An item is an index, or an (epoch, index) pair from EpochSampler.
    Returns a dict of numpy arrays: points (n,3) f32, target (n,m) f32, keypoints (m,3)
    f32, keypoint_index (m,) i64 (-1: point dropped or not drawn), camera (n,) i64, name.
    """

    def __init__(self, files: Sequence[str | Path], *, train: bool = False,
                 aug: Mapping | None = None, target: Mapping | None = None,
                 schema: KeypointSchema = CATTLE, train_points: int | None = 16384,
                 seed: int = 0, cohort: str = ""):
        self.files = [Path(f) for f in files]
        self.cohort = str(cohort)  # what the scans are for ("val", "test_curve", ...): in every batch
        self.train = train
        self.aug = check_config(aug)  # plain dicts: pickles cheaply to workers
        self.target = dict(target or {})
        self.schema = schema
        self.train_points = train_points
        self.seed = int(seed)
        self.epoch = 0  # used when items are plain indices
        if train_points is not None and train_points < 1:
            raise SemkpError(f"data.train_points = {train_points}: expected a positive number")

    def __len__(self) -> int:
        return len(self.files)

    def read(self, index: int) -> Scan:
        scan = io.read_npz(self.files[index])
        if scan.m != self.schema.m:
            raise SemkpError(f"scan has {scan.m} keypoints, the keypoint schema has "
                             f"{self.schema.m}", self.files[index])
        return scan

    def __getitem__(self, item: int | tuple[int, int]) -> dict:
        epoch, index = item if isinstance(item, tuple) else (self.epoch, item)
        scan = self.read(index)
        if self.train:
            rng = np.random.default_rng([self.seed, int(epoch), int(index)])
            scan, target = augment(scan, rng, self.aug, self.target, self.schema)
            # a keypoint's main cameras dropped (aug.occlusion): its own stream too
            scan, target = augment_occlusion(scan, target, np.random.default_rng(
                [self.seed, int(epoch), int(index), 2]), self.aug)
            # where the cloud ends (aug.strays / aug.cut): a stream of its own, so these
            # parts on or off leave every other draw of the sample as it was
            scan, target = augment_cloud_end(scan, target, np.random.default_rng(
                [self.seed, int(epoch), int(index), 1]), self.aug, self.schema)
            if self.train_points is not None:
                rows = draw_points(rng, scan.n, self.train_points)
                scan, target = scan.select(rows), target[rows]
        else:
            target = compute_targets(scan, self.target)
        return {"points": scan.points, "target": target, "keypoints": scan.keypoints,
                "keypoint_index": scan.keypoint_index, "camera": scan.camera, "name": scan.name,
                "cohort": self.cohort}


class EpochSampler(Sampler):
    """Yields (epoch, index) for every index, shuffled by rng([seed, epoch]) if asked.
    `set_epoch` is called by Lightning at every epoch start (and by DataModule.set_epoch)."""

    def __init__(self, n: int, shuffle: bool = True, seed: int = 0):
        self.n, self.shuffle, self.seed, self.epoch = n, shuffle, int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.n

    def __iter__(self) -> Iterator[tuple[int, int]]:
        order = (np.random.default_rng([self.seed, self.epoch]).permutation(self.n)
                 if self.shuffle else np.arange(self.n))
        return iter([(self.epoch, int(i)) for i in order])


class Collate:
    """Stack items into a batch (see the module docstring); picklable.

    precompute: the backbone's `make_precompute()` object, called here on the (B,n,3)
    float32 points so neighbourhoods are built in the loader workers; its dict goes
    under `nbrs` (None without precompute).
    """

    def __init__(self, precompute: Callable[[np.ndarray], dict] | None = None):
        self.precompute = precompute

    def __call__(self, items: list[dict]) -> dict:
        sizes = {it["points"].shape[0] for it in items}
        if len(sizes) > 1:
            names = [it["name"] for it in items]
            raise SemkpError(f"scans {names} have different point counts {sorted(sizes)}: "
                             f"batch them one at a time (data.eval_batch_size=1) or "
                             f"preprocess them to one n_points")
        stack = lambda key, dt: torch.from_numpy(np.stack([it[key] for it in items]).astype(dt, copy=False))
        points = np.stack([it["points"] for it in items]).astype(np.float32, copy=False)
        batch = {
            "points": torch.from_numpy(points),
            "target": stack("target", np.float32),
            "keypoints": stack("keypoints", np.float32),
            "keypoint_index": stack("keypoint_index", np.int64),
            "camera": stack("camera", np.int64),
            "name": [it["name"] for it in items],
            "cohort": items[0].get("cohort", ""),  # one loader, one dataset: one cohort per batch
            "nbrs": None if self.precompute is None else self.precompute(points),
        }
        return batch


# ----------------------------------------------------------------------------- workers
def _worker_init(worker_id: int) -> None:
    keep_freed_memory()  # see semkp.memory
    torch.set_num_threads(1)  # numpy work per worker; threads would oversubscribe cores


def worker_context(num_workers: int) -> multiprocessing.context.BaseContext | None:
    """The multiprocessing context for the loader workers: None (torch's default) unless
    this process runs under a non-standard default start method.

    Why: a job of `hydra/launcher=parallel` runs inside a joblib (loky) worker, whose
    default context is loky's; DataLoader workers started from it fail ("'Process'
    object has no attribute 'env'"). Those jobs get the platform's own default method
    (fork on Linux, spawn on macOS / Windows) instead.
    """
    if num_workers <= 0:
        return None
    standard = multiprocessing.get_all_start_methods()  # the platform's default first
    if multiprocessing.get_start_method(allow_none=True) in (None, *standard):
        return None
    return multiprocessing.get_context(standard[0])


# ----------------------------------------------------------------------------- datamodule
def _as_dicts(cfg) -> dict | None:
    """A (possibly OmegaConf) mapping as plain resolved dicts (picklable, no parents)."""
    if cfg is None:
        return None
    try:
        from omegaconf import DictConfig, OmegaConf
        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf comes with hydra
        pass
    return {k: _as_dicts(v) if isinstance(v, Mapping) else v for k, v in dict(cfg).items()}


def _as_object(obj):
    """hydra.utils.instantiate turns a dataclass passed as a keyword (the backbones'
    precompute objects are frozen dataclasses) into a structured DictConfig; get the
    instance back."""
    try:
        from omegaconf import DictConfig, OmegaConf
    except ImportError:  # pragma: no cover
        return obj
    if isinstance(obj, DictConfig):
        return OmegaConf.to_object(obj)
    return obj


class KeypointDataModule(L.LightningDataModule):
    """Train / val / test loaders from config (conf/data/*.yaml).

    source: {kind: folder, root, train, test, test_fraction}
            or {kind: synthetic, generator, cache_dir} (ROOT/train, ROOT/test cohorts)
    split:  {n_train, val_fraction, seed} (conf/split/*.yaml): validation held out of
            the training cohort, then n_train of the rest (all if null); test = the
            other cohort (or a seeded random part of a single folder)
    aug:    conf/aug/*.yaml (training only); target: {form, eps}; keypoints: the schema
    precompute: the backbone's picklable precompute (injected by semkp.train)

    Bad data (empty data set after the split, a split larger than the cohort, a scan
    whose keypoint count is not the schema's) raises SemkpError in setup, before training.
    """

    def __init__(self, *, source: Mapping, split: Mapping, aug: Mapping | None, target: Mapping,
                 keypoints: Mapping, batch_size: int, eval_batch_size: int | None,
                 train_points: int | None, num_workers: int, seed: int, pin_memory: bool,
                 test_curve: int, precompute: Callable | None = None):
        # Every value is conf/data/'s (data/_base.yaml and the source file); only
        # `precompute` comes from code (the backbone's neighbourhood function).
        super().__init__()
        self.source = _as_dicts(source) or {}
        self.split = _as_dicts(split) or {}
        missing = [k for k in ("n_train", "val_fraction", "seed") if k not in self.split]
        if missing:
            raise SemkpError(f"data.split: missing {', '.join(missing)} (see conf/split/full.yaml)")
        self.aug = check_config(_as_dicts(aug))
        self.target = _as_dicts(target) or {}
        self.schema = KeypointSchema.from_config(_as_dicts(keypoints))
        self.batch_size = int(batch_size)
        self.eval_batch_size = int(eval_batch_size or batch_size)
        self.train_points = train_points
        self.num_workers = int(num_workers)
        self.seed = int(seed)
        self.pin_memory = bool(pin_memory)
        self.test_curve = int(test_curve)
        if self.test_curve < -1:
            raise SemkpError(f"data.test_curve = {test_curve}: expected 0 (off), -1 (every test "
                             "scan) or the number of test scans evaluated each epoch")
        #: What each validation loader holds (see val_dataloader); batches also carry it as
        #: batch["cohort"], which is what the LightningModule reads.
        self.val_loader_names: list[str] = []
        self.n_points: int | None = None
        self.collate = Collate(_as_object(precompute))
        self.files: dict[str, list[Path]] = {}
        self.datasets: dict[str, ScanDataset] = {}
        self._train_sampler: EpochSampler | None = None

    # -- where the scans are
    def _cohort_folders(self) -> tuple[Path, Path | None]:
        """(training cohort folder, test cohort folder or None for a random split)."""
        kind = self.source.get("kind", "folder")
        if kind == "synthetic":
            cache = self.source.get("cache_dir")  # None: semkp.synthetic's default folder
            from semkp.synthetic import ensure_synthetic
            root = ensure_synthetic(self.source.get("generator"), cache,
                                    n_jobs=int(self.source.get("n_jobs", 1)))
            return root / "train", root / "test"
        if kind == "folder":
            root = self.source.get("root")
            if root in (None, "", "???"):
                raise SemkpError("data.source.root is not set: data=folder data.source.root=ROOT")
            root = Path(str(root)).expanduser()
            sub = lambda key: root / str(self.source[key]) if self.source.get(key) else None
            return sub("train") or root, sub("test")
        raise SemkpError(f"data.source.kind = '{kind}': expected 'folder' or 'synthetic'")

    def prepare_data(self) -> None:
        if self.source.get("kind") == "synthetic":  # generate once, on one process
            self._cohort_folders()

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        train_dir, test_dir = self._cohort_folders()
        cohort = find_scans(train_dir)
        if test_dir is None:
            frac = float(self.source.get("test_fraction", 0.2))
            if not 0 < frac < 1:
                raise SemkpError(f"data.source.test_fraction = {frac}: expected a number in (0, 1)")
            perm = np.random.default_rng([int(self.split["seed"]), 1]).permutation(len(cohort))
            n_test = max(1, int(round(frac * len(cohort))))
            test = sorted(cohort[i] for i in perm[:n_test])
            cohort = sorted(cohort[i] for i in perm[n_test:])
        else:
            test = find_scans(test_dir)
        train, val = split_cohort(cohort, self.split["n_train"], float(self.split["val_fraction"]),
                                  int(self.split["seed"]), where=f"training cohort {train_dir}")
        self.files = {"train": train, "val": val, "test": test}
        counts = check_keypoint_count(train + val + test, self.schema.m)
        # The points per scan the model is trained on (preprocess's n_points), for the
        # checkpoint's meta: inference subsamples larger scans to it.
        self.n_points = max(counts[:len(train)], default=None)
        common = dict(target=self.target, schema=self.schema, seed=self.seed)
        self.datasets = {
            "train": ScanDataset(train, train=True, aug=self.aug, train_points=self.train_points,
                                 cohort="train", **common),
            "val": ScanDataset(val, cohort="val", **common),
            "test": ScanDataset(test, cohort="test", **common),
        }
        if self.test_curve:  # a fixed, evenly spread part of the test cohort, every epoch
            n = len(test) if self.test_curve == -1 else min(self.test_curve, len(test))
            pick = np.unique(np.linspace(0, len(test) - 1, n).round().astype(int)) if n else []
            self.files["test_curve"] = [test[i] for i in pick]
            self.datasets["test_curve"] = ScanDataset(self.files["test_curve"], cohort="test_curve",
                                                      **common)

    # -- epochs
    def set_epoch(self, epoch: int) -> None:
        """Epoch of the training augmentation (Lightning sets it through the sampler)."""
        if self._train_sampler is not None:
            self._train_sampler.set_epoch(epoch)

    # -- loaders
    def _loader(self, ds: ScanDataset, batch_size: int, sampler: Sampler | None) -> DataLoader:
        workers = self.num_workers
        return DataLoader(ds, batch_size=batch_size, sampler=sampler, shuffle=False,
                          collate_fn=self.collate, num_workers=workers,
                          worker_init_fn=_worker_init if workers else None,
                          multiprocessing_context=worker_context(workers),
                          persistent_workers=workers > 0, pin_memory=self.pin_memory)

    def train_dataloader(self) -> DataLoader:
        ds = self._dataset("train")
        self._train_sampler = EpochSampler(len(ds), shuffle=True, seed=self.seed)
        if self.trainer is not None:  # e.g. a resumed run: start at the trainer's epoch
            self._train_sampler.set_epoch(self.trainer.current_epoch)
        return self._loader(ds, self.batch_size, self._train_sampler)

    def val_dataloader(self) -> DataLoader | list[DataLoader]:
        """The validation scans; with `test_curve` also part of the test cohort as a
        second loader (the paper's figure plots the test loss per epoch). The test scans
        only ever give `test_curve/*` curves: checkpoints are chosen on `val/*` alone."""
        self._dataset("val")  # sets up on first use
        names = [n for n in ("val", "test_curve") if len(self.datasets.get(n, ()))]
        self.val_loader_names = names
        if not names:
            return []  # val_fraction 0 and no test curve: Lightning skips validation
        loaders = [self._loader(self._dataset(n), self.eval_batch_size, None) for n in names]
        return loaders[0] if names == ["val"] else loaders

    def eval_loader(self, name: str) -> DataLoader:
        """A loader of the `name` split (train, val, test) as evaluation reads it: every
        point, no augmentation, in file order (the training set's items are augmented;
        use it for val and test)."""
        return self._loader(self._dataset(name), self.eval_batch_size, None)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self._dataset("test"), self.eval_batch_size, None)

    def _dataset(self, name: str) -> ScanDataset:
        if not self.datasets:
            self.setup()
        return self.datasets[name]


def datamodule_for_checkpoint(data_cfg, meta: dict):
    """The configured DataModule, set up for evaluation, built with a checkpoint's
    keypoint schema and target (meta of semkp.train.checkpoint_meta), not the config's:
    evaluate and robustness score a model on the targets it was trained for."""
    from hydra.utils import instantiate
    dm = instantiate(data_cfg, _partial_=True)(
        target=meta.get("target") or {}, keypoints=meta["keypoints"], precompute=None)
    dm.setup("test")
    return dm
