"""PointNet++ speed and memory (issue 5: train step, batch 4, 8192 points <= 1.0 s).

For each (points, batch): the neighbourhood pipeline on CPU (`make_precompute()`, what the
collate runs; split into FPS, ball query and 3-NN), the same with the PyTorch ops
(`search="torch"`, on CPU here), a train step (forward + backward + SGD step) given the
neighbourhoods, the same with forward computing them (nbrs=None), inference of one scan
(eval, no_grad, search included) and the peak memory of a train step. Each configuration
runs in its own process, so that peak memory is `resource.getrusage` maxrss of that
process minus its resident size just before the first train step (torch's CPU allocator
is invisible to tracemalloc). Times are medians. The cloud is a toy animal ~2 m long
(body, neck, head, four legs) sampled on its surface, so radii and densities are those of
a scan (median spacing ~6.6 mm at 20000 points).

    python benchmarks/bench_pointnet2.py [--points 8192 20000] [--batch 1 4] [--repeat 3]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def toy_animal(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) float32 metres on the surface of a cow-sized blob (body 1.5 m, legs 0.7 m).

    y runs along the animal (head at -y), z up, as in RIG.md; area-weighted sampling of
    an ellipsoid body, a neck and head (ellipsoids) and four open cylinders as legs.
    """
    rng = np.random.default_rng(seed)
    # (kind, centre, semi-axes / (radius, half-length)) and rough areas in m^2
    parts = [("ell", (0.0, 0.0, 0.0), (0.28, 0.75, 0.32), 2.6),
             ("ell", (0.0, -0.85, 0.15), (0.14, 0.25, 0.16), 0.45),   # neck
             ("ell", (0.0, -1.15, 0.25), (0.11, 0.24, 0.12), 0.30)]   # head
    for x in (-0.16, 0.16):
        for y in (-0.5, 0.55):
            parts.append(("cyl", (x, y, -0.6), (0.07, 0.35), 0.31))
    area = np.array([p[3] for p in parts])
    counts = rng.multinomial(n, area / area.sum())
    out = []
    for (kind, c, ax, _), k in zip(parts, counts):
        if kind == "ell":
            v = rng.normal(size=(k, 3))
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            out.append(v * ax + c)
        else:
            t = rng.uniform(0, 2 * np.pi, k)
            h = rng.uniform(-ax[1], ax[1], k)
            out.append(np.stack([ax[0] * np.cos(t), ax[0] * np.sin(t), h], 1) + c)
    pts = np.concatenate(out)
    return pts[rng.permutation(n)].astype(np.float32)


def _median(fn, repeat, warmup=1):
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def run_one(n: int, batch: int, repeat: int, width: float, torch_search: bool) -> dict:
    import torch

    from semkp.models import PointNet2
    from semkp.models import sampling

    torch.manual_seed(0)
    model = PointNet2(out_channels=6, width=width)
    pre = model.make_precompute()
    pts_np = np.stack([toy_animal(n, seed=s) for s in range(batch)])
    pts = torch.from_numpy(pts_np)
    target = torch.rand(batch, n, 6)
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    res = {"n": n, "batch": batch}

    def step(nb):
        opt.zero_grad(set_to_none=True)
        loss = torch.nn.functional.mse_loss(model(pts, nb), target)
        loss.backward()
        opt.step()

    # memory first, before the timings below raise the process's peak
    nbrs = pre(pts_np)
    model.train()
    with open("/proc/self/statm") as f:
        rss_now = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024  # KiB
    step(nbrs)
    res["peak_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_now) / 1024

    # the pipeline, whole and by part (one cloud after another, as the collate does)
    res["search"] = _median(lambda: pre(pts_np), repeat)
    parts = {"fps": 0.0, "ball": 0.0, "3nn": 0.0}
    from scipy.spatial import cKDTree
    for p in pts_np:
        sizes = pre.sizes(n)
        for level in range(1, len(sizes)):
            t = time.perf_counter()
            pick = sampling.farthest_point_sample(p, sizes[level], method=pre.fps)
            t1 = time.perf_counter()
            tree = cKDTree(p)
            for r, k in zip(pre.radius[level - 1], pre.nsample[level - 1]):
                sampling.ball_query(tree, p[pick], r, k)
            t2 = time.perf_counter()
            sampling.three_nn(p, p[pick])
            t3 = time.perf_counter()
            parts["fps"] += t1 - t
            parts["ball"] += t2 - t1
            parts["3nn"] += t3 - t2
            p = p[pick]
    res.update(parts)
    if torch_search:
        res["search_torch"] = _median(lambda: pre.torch(pts), 1, warmup=0)

    res["train"] = _median(lambda: step(nbrs), repeat, warmup=0)
    res["train_total"] = _median(lambda: step(None), repeat)
    model.eval()
    one = pts[:1]
    with torch.no_grad():
        res["infer"] = _median(lambda: model(one), repeat)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[8192, 20000])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--width", type=float, default=1.0)
    ap.add_argument("--torch-search", action="store_true",
                    help="also time the PyTorch search ops (slow on CPU: ~1 s per level-1 FPS)")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # "n,batch": child process
    args = ap.parse_args()
    if args.one:
        n, b = map(int, args.one.split(","))
        print(json.dumps(run_one(n, b, args.repeat, args.width, args.torch_search)))
        return

    import torch
    rows = []
    for n in args.points:
        for b in args.batch:
            cmd = [sys.executable, __file__, "--one", f"{n},{b}", "--repeat", str(args.repeat),
                   "--width", str(args.width)] + (["--torch-search"] if args.torch_search else [])
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))
    load = os.getloadavg()[0]
    print(f"PointNet++ (width {args.width}, one process per row), "
          f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} cores, "
          f"load average {load:.1f} at the end\n")
    head = ["points", "batch", "search CPU s (fps/ball/3nn)", "train step s (nbrs given)",
            "train step s (search in forward)", "search share", "inference 1 scan s",
            "peak train MB (maxrss delta)"]
    if args.torch_search:
        head.insert(3, "search torch-CPU s")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        cells = [r["n"], r["batch"], f"{r['search']:.3f} ({r['fps']:.3f}/{r['ball']:.3f}/{r['3nn']:.3f})",
                 f"{r['train']:.3f}", f"{r['train_total']:.3f}",
                 f"{100 * r['search'] / (r['search'] + r['train']):.0f} %", f"{r['infer']:.3f}",
                 f"{r['peak_mb']:.0f}"]
        if args.torch_search:
            cells.insert(3, f"{r['search_torch']:.3f}")
        print("| " + " | ".join(map(str, cells)) + " |")


if __name__ == "__main__":
    main()
