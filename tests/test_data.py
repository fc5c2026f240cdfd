"""semkp.data: datasets over npz folders, splits, batches and the LightningDataModule."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from semkp import data as D
from semkp import io
from semkp.augment import compute_targets
from semkp.errors import SemkpError
from semkp.scan import CATTLE
from semkp.scan import Scan

CONF = Path(__file__).resolve().parents[1] / "conf"
N = 120  # points per tiny scan
ALL = {p: {"enabled": True} for p in
       ("calibration", "dropout", "scale", "flip", "shear_sideway", "shear_forward")}
REF = {"form": "reference", "eps": 10.0}


def tiny_scan(seed: int, n: int = N, m: int = 6) -> Scan:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3)) * [0.4, 0.8, 0.5]
    kpi = rng.choice(n, m, replace=False)
    geo = 1.1 * np.linalg.norm(p[:, None] - p[kpi][None], axis=2)
    return Scan(points=p, camera=rng.integers(0, 5, n), keypoint_index=kpi, keypoints=p[kpi],
                geodesic=geo, name=f"cow{seed:03d}")


def write_cohort(folder: Path, count: int, start: int = 0, **kw) -> list[Path]:
    out = []
    for i in range(start, start + count):
        s = tiny_scan(i, **kw)
        path = folder / io.PREPROCESSED / f"{s.name}.npz"
        io.write_npz(path, s, compute_targets(s))
        out.append(path)
    return out


@pytest.fixture
def root(tmp_path):
    write_cohort(tmp_path / "train", 10)
    write_cohort(tmp_path / "test", 3, start=100)
    return tmp_path


CATTLE_CFG = {"names": list(CATTLE.names), "flip_permutation": list(CATTLE.flip_permutation)}


def make_dm(root, **kw) -> D.KeypointDataModule:
    args = dict(source={"kind": "folder", "root": str(root), "train": "train", "test": "test"},
                split={"n_train": None, "val_fraction": 0.2, "seed": 0}, aug=ALL, target=REF,
                keypoints=CATTLE_CFG, batch_size=3, eval_batch_size=None, train_points=64,
                num_workers=0, seed=7, pin_memory=False, test_curve=0)
    args.update(kw)
    return D.KeypointDataModule(**args)


@dataclass(frozen=True)
class Precompute:
    """A picklable stand-in for a backbone's precompute (a frozen dataclass, like theirs):
    nearest neighbour of each point."""

    k: int = 1

    def __call__(self, points: np.ndarray) -> dict:
        d = ((points[:, :, None] - points[:, None]) ** 2).sum(-1)
        np.einsum("bii->bi", d)[:] = np.inf
        return {"nn": torch.from_numpy(d.argmin(-1))}


# ----------------------------------------------------------------------------- files, splits
def test_find_scans_both_layouts(tmp_path):
    write_cohort(tmp_path / "a", 2)
    assert [f.name for f in D.find_scans(tmp_path / "a")] == ["cow000.npz", "cow001.npz"]
    flat = tmp_path / "b"
    flat.mkdir()
    io.write_npz(flat / "x.npz", tiny_scan(0), np.zeros((N, 6)))
    assert [f.name for f in D.find_scans(flat)] == ["x.npz"]


def test_find_scans_says_to_preprocess(tmp_path):
    (tmp_path / io.CLOUDS).mkdir()
    with pytest.raises(SemkpError, match="semkp.preprocess"):
        D.find_scans(tmp_path)
    with pytest.raises(SemkpError, match="not found"):
        D.find_scans(tmp_path / "missing")


def test_split_is_seeded_nested_and_keeps_val(tmp_path):
    files = [tmp_path / f"s{i:03d}.npz" for i in range(300)]
    tr200, val = D.split_cohort(files, 200, 0.1, seed=0)
    tr100, val100 = D.split_cohort(files, 100, 0.1, seed=0)
    tr50, _ = D.split_cohort(files, 50, 0.1, seed=0)
    full, _ = D.split_cohort(files, None, 0.1, seed=0)
    assert len(val) == 30 and val == val100 and not set(val) & set(full)
    assert len(full) == 270 and set(tr50) < set(tr100) < set(tr200) < set(full)
    assert D.split_cohort(files, 200, 0.1, seed=1)[0] != tr200
    with pytest.raises(SemkpError, match="asks for 280 training scans.*270 are left"):
        D.split_cohort(files, 280, 0.1, seed=0)
    with pytest.raises(SemkpError, match="no training scans left"):
        D.split_cohort(files[:1], None, 0.5, seed=0)


# ----------------------------------------------------------------------------- dataset
def test_eval_items_use_every_point_without_augmentation(root):
    files = D.find_scans(root / "test")
    ds = D.ScanDataset(files, target=REF)
    item = ds[0]
    scan = io.read_npz(files[0])
    assert item["points"].shape == (N, 3) and item["target"].shape == (N, 6)
    assert np.array_equal(item["points"], scan.points)
    np.testing.assert_array_equal(item["target"], compute_targets(scan, REF))


def test_train_items_fixed_size_and_seeded(root):
    files = D.find_scans(root / "train")
    ds = D.ScanDataset(files, train=True, aug=ALL, target=REF, train_points=64, seed=3)
    a, b, c = ds[(0, 2)], ds[(0, 2)], ds[(1, 2)]
    assert a["points"].shape == (64, 3) and a["target"].shape == (64, 6)
    assert a["camera"].shape == (64,) and a["keypoint_index"].shape == (6,)
    assert all(np.array_equal(a[k], b[k]) for k in ("points", "target", "camera"))
    assert not np.array_equal(a["points"], c["points"])  # a new epoch, a new draw
    kpi = a["keypoint_index"]  # a kept keypoint still indexes its own row (target 1 there)
    ok = kpi >= 0
    assert np.all(a["target"][kpi[ok], np.flatnonzero(ok)] == 1.0)


def test_train_pads_by_repetition(root):
    files = D.find_scans(root / "train")
    ds = D.ScanDataset(files, train=True, aug=None, target=REF, train_points=300)
    item = ds[(0, 0)]
    assert item["points"].shape == (300, 3)
    uniq = np.unique(item["points"], axis=0)
    assert len(uniq) == N  # every point at least once, the rest repeated


def test_draw_points():
    rng = np.random.default_rng(0)
    r = D.draw_points(rng, 100, 40)
    assert len(set(r.tolist())) == 40
    r = D.draw_points(rng, 10, 25)
    assert set(r.tolist()) == set(range(10)) and len(r) == 25


def test_dataset_reads_lazily(tmp_path):
    ds = D.ScanDataset([tmp_path / "nothing_here.npz"])
    assert len(ds) == 1
    with pytest.raises(SemkpError, match="missing"):
        ds[0]


# ----------------------------------------------------------------------------- datamodule
def test_datamodule_batches(root):
    dm = make_dm(root, precompute=Precompute())
    dm.setup("fit")
    assert len(dm.files["train"]) == 8 and len(dm.files["val"]) == 2 and len(dm.files["test"]) == 3
    batch = next(iter(dm.train_dataloader()))
    assert batch["points"].shape == (3, 64, 3) and batch["points"].dtype == torch.float32
    assert batch["target"].shape == (3, 64, 6) and batch["target"].dtype == torch.float32
    assert batch["keypoints"].shape == (3, 6, 3) and batch["keypoint_index"].dtype == torch.int64
    assert batch["camera"].shape == (3, 64) and len(batch["name"]) == 3
    assert batch["nbrs"]["nn"].shape == (3, 64)
    val = next(iter(dm.val_dataloader()))
    assert val["points"].shape == (2, N, 3)  # every point
    test = next(iter(dm.test_dataloader()))
    assert test["target"].shape == (3, N, 6)


def test_no_precompute_gives_none(root):
    dm = make_dm(root)
    assert next(iter(dm.val_dataloader()))["nbrs"] is None


def test_collate_refuses_mixed_sizes(root):
    items = [D.ScanDataset(D.find_scans(root / "test"))[0]]
    items.append({**items[0], "points": items[0]["points"][:10], "name": "short"})
    with pytest.raises(SemkpError, match="eval_batch_size=1"):
        D.Collate()(items)


def _epochs(dm, epochs=2):
    loader = dm.train_dataloader()
    out = []
    for e in range(epochs):
        dm.set_epoch(e)
        out.append([{k: v.clone() for k, v in b.items() if isinstance(v, torch.Tensor)}
                    | {"name": b["name"], "nn": b["nbrs"]["nn"].clone()} for b in loader])
    return out


def test_reproducible_across_num_workers(root):
    a = _epochs(make_dm(root, num_workers=0, precompute=Precompute()))
    b = _epochs(make_dm(root, num_workers=2, precompute=Precompute()))
    assert len(a[0]) == len(b[0]) == 3  # 8 scans in batches of 3
    for ea, eb in zip(a, b):
        for ba, bb in zip(ea, eb):
            assert ba["name"] == bb["name"]
            for k in ("points", "target", "keypoints", "keypoint_index", "camera", "nn"):
                assert torch.equal(ba[k], bb[k]), k
    assert not torch.equal(a[0][0]["points"], a[1][0]["points"])  # epochs differ


def test_loader_workers_get_the_platform_context_under_a_foreign_default(monkeypatch):
    import multiprocessing
    assert D.worker_context(0) is None and D.worker_context(2) is None  # torch's default
    # inside a joblib (loky) job the default start method is "loky": workers started from
    # its context fail, so they get the platform's default instead
    monkeypatch.setattr(multiprocessing, "get_start_method", lambda allow_none=False: "loky")
    ctx = D.worker_context(2)
    assert ctx.get_start_method() == multiprocessing.get_all_start_methods()[0]
    assert D.worker_context(0) is None


def test_single_folder_random_split(tmp_path):
    write_cohort(tmp_path, 10)
    dm = make_dm(tmp_path, source={"kind": "folder", "root": str(tmp_path), "train": None,
                                   "test": None, "test_fraction": 0.3})
    dm.setup()
    f = dm.files
    assert len(f["test"]) == 3 and len(f["val"]) == 1 and len(f["train"]) == 6
    assert not set(f["test"]) & set(f["train"] + f["val"])


def test_bad_data_raises_before_training(root, tmp_path):
    with pytest.raises(SemkpError, match="asks for 50 training scans"):
        make_dm(root, split={"n_train": 50, "val_fraction": 0.2, "seed": 0}).setup()
    with pytest.raises(SemkpError, match="schema has 6"):
        bad = tmp_path / "bad"
        write_cohort(bad / "train", 3, m=5)
        write_cohort(bad / "test", 1, start=50)
        make_dm(bad, split={"n_train": None, "val_fraction": 0.0, "seed": 0}).setup()
    with pytest.raises(SemkpError, match="no training scans left"):
        one = tmp_path / "one"
        write_cohort(one / "train", 1)
        write_cohort(one / "test", 1, start=50)
        make_dm(one).setup()
    with pytest.raises(SemkpError, match="root is not set"):
        make_dm(root, source={"kind": "folder", "root": "???"}).setup()


def test_lightning_sets_the_epoch(root):
    """Fit two epochs: the batches Lightning sees are dataset[(epoch, index)]."""
    import lightning as L

    seen = []

    class Probe(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, i):
            seen.append((self.current_epoch, batch["name"], batch["points"].clone()))
            return (self.w - batch["target"].mean()) ** 2

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    dm = make_dm(root, split={"n_train": 4, "val_fraction": 0.2, "seed": 0}, batch_size=4)
    trainer = L.Trainer(max_epochs=2, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, limit_val_batches=0)
    trainer.fit(Probe(), datamodule=dm)
    assert [e for e, _, _ in seen] == [0, 1]
    ds = dm.datasets["train"]
    for epoch, names, pts in seen:
        order = np.random.default_rng([7, epoch]).permutation(4)
        assert names == [ds.files[i].stem for i in order]
        assert torch.equal(pts[0], torch.from_numpy(ds[(epoch, int(order[0]))]["points"]))


# ----------------------------------------------------------------------------- configs
def _compose(tmp_path, overrides):
    """Compose data/split/aug/target from conf/ under a minimal primary config."""
    from hydra import compose, initialize_config_dir
    (tmp_path / "primary.yaml").write_text(
        "defaults:\n  - keypoints: cattle\n  - target: reference\n  - data: folder\n"
        "  - split: full\n  - aug: all\n  - _self_\nseed: 5\n"
        f"hydra:\n  searchpath:\n    - file://{CONF}\n")
    with initialize_config_dir(config_dir=str(tmp_path), version_base="1.3"):
        return compose(config_name="primary", overrides=overrides)


def test_folder_config_instantiates(root, tmp_path):
    from hydra.utils import instantiate
    (tmp_path / "c").mkdir()
    cfg = _compose(tmp_path / "c", [f"data.source.root={root}", "data.num_workers=0", "split=n50"])
    assert cfg.split.n_train == 50 and cfg.data.seed == 5
    cfg.split.n_train = 4
    dm = instantiate(cfg.data, precompute=Precompute())
    dm.setup()
    assert len(dm.files["train"]) == 4 and dm.aug["flip"]["enabled"]
    assert dm.target == {"form": "reference", "eps": 10.0} and dm.seed == 5
    assert isinstance(dm.collate.precompute, Precompute)  # not Hydra's DictConfig of it


@pytest.mark.parametrize("split, n", [("full", None), ("n200", 200), ("n100", 100), ("n50", 50)])
def test_split_configs(tmp_path, split, n):
    cfg = _compose(tmp_path, [f"split={split}", "data.source.root=x"])
    assert cfg.split.n_train == n and cfg.split.val_fraction == 0.1 and cfg.split.seed == 0


def test_synthetic_config_composes_and_shares_the_synthesize_cache(tmp_path, monkeypatch):
    from semkp.synthetic.cache import default_cache_dir
    cfg = _compose(tmp_path, ["data=synthetic", "synthetic@data.source.generator=tiny"])
    assert cfg.data.source.kind == "synthetic"
    assert cfg.data.source.cache_dir is None  # semkp.synthetic's default, as synthesize uses
    assert cfg.data.source.generator.n_points == 2048
    monkeypatch.setenv("SEMKP_CACHE", str(tmp_path / "cache"))
    assert default_cache_dir() == tmp_path / "cache"
    monkeypatch.delenv("SEMKP_CACHE")
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert default_cache_dir() == Path.home() / ".cache" / "semkp" / "synthetic"
