"""Inference speed of `semkp.inference.predict` (issue 7: one 20000-point scan on the 2-core CPU,
loading excluded, <= 1 s for either backbone).

Times `Predictor.predict` (the call predict makes per scan: neighbourhood search,
forward in eval mode under inference_mode, keypoint extraction and confidence), with the
mirror averaging (two passes, the default) and without it, on the
toy animal of bench_pointnet2 (median spacing like a real scan's), for each backbone at
its conf/backbone/*.yaml defaults and both extractions, and splits the time into the
neighbourhood search (`make_precompute()`) and the rest. Weights are random: the cost
does not depend on them. Loading the checkpoint and reading/writing files are
excluded. Times are median and min wall and median CPU time (user + sys) of --repeat
runs; the machine is shared with other jobs, so the min wall time is the better
estimate of a quiet machine, and CPU time / threads bounds it from below.

    python benchmarks/bench_predict.py [--points 20000] [--repeat 5] [--threads N]
        [--backbone pointnet2 kpconv] [--device cpu|cuda]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402


def _times(fn, repeat: int, warmup: int = 1, sync=lambda: None):
    """(median wall, min wall, median CPU) seconds of fn()."""
    for _ in range(warmup):
        fn()
        sync()
    wall, cpu = [], []
    for _ in range(repeat):
        c, t = time.process_time(), time.perf_counter()
        fn()
        sync()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.min(wall)), float(np.median(cpu))


def make_predictor(backbone: str, device: str, n_points: int):
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from semkp.inference import Predictor
    from semkp.scan import CATTLE
    cfg = OmegaConf.load(Path(__file__).resolve().parent.parent / "conf" / "backbone" / f"{backbone}.yaml")
    net = instantiate(cfg, out_channels=CATTLE.m).eval().to(device)
    meta = {"backbone": OmegaConf.to_container(cfg), "n_points": n_points}
    return Predictor(net=net, schema=CATTLE, meta=meta, device=torch.device(device),
                     n_points=n_points, min_points=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--backbone", nargs="+", default=["pointnet2", "kpconv"])
    ap.add_argument("--device", default="cpu")
    args, _ = ap.parse_known_args(argv)  # run_all passes every script the same flags
    if args.threads:
        torch.set_num_threads(args.threads)
    from benchmarks.bench_pointnet2 import toy_animal
    from benchmarks.common import machine, table
    from semkp.memory import keep_freed_memory
    keep_freed_memory()
    pts = toy_animal(args.points)
    sync = torch.cuda.synchronize if args.device.startswith("cuda") else (lambda: None)
    rows = []
    for bb in args.backbone:
        pred = make_predictor(bb, args.device, args.points)
        pre = pred.net.make_precompute()
        t_nb = _times(lambda: pre(pts[None]), args.repeat)
        for mirror in (True, False):  # the default (two passes, semkp.models.mirror) and one
            pred.mirror = mirror
            for method in ("argmax", "refined"):
                med, mn, cpu = _times(lambda: pred.predict(pts, method), args.repeat, sync=sync)
                rows.append([bb, "yes" if mirror else "no", method, med, mn, cpu, t_nb[1],
                             "yes" if mn <= 1.0 else "NO"])
    print(f"{machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"device {args.device}, load avg {os.getloadavg()[0]:.2f}; {args.points} points, "
          f"{args.repeat} runs")
    print(table(["backbone", "mirror", "keypoints", "median s", "min s", "CPU s", "search, one pass (min) s",
                 "<= 1 s"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
