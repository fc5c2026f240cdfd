"""PointNet++ speed and memory (issue 5: train step, batch 4, 8192 points <= 1.0 s).

For each (points, batch): the neighbourhood pipeline on CPU (`make_precompute()`, what the
collate runs; split into FPS, ball query and 3-NN), optionally the same with the PyTorch
ops (`--torch-search`), a train step (forward + backward + SGD step) given the
neighbourhoods, the same with forward computing them (nbrs=None), inference of one scan
(eval, no_grad, search included) and the peak memory of a train step. Each configuration
runs in its own process, so that peak memory is `resource.getrusage` maxrss of that
process minus its resident size just before the first train step (torch's CPU allocator
is invisible to tracemalloc; on CUDA it is max_memory_allocated). Times are the median,
the min and the median CPU time (user + sys) of --repeat runs: on a machine shared with
other jobs, the min and, with --threads 1, the CPU time are the better estimates. By
default glibc is told to keep freed memory (`keep_freed_memory`, --malloc default to
compare). The cloud is a toy animal ~2 m long (body, neck, head, four legs) sampled on
its surface: median spacing 6.8 mm at 20000 points, like a scan's 6.6 mm.

    python benchmarks/bench_pointnet2.py [--points 8192 20000] [--batch 1 4] [--repeat 5]
        [--width 1] [--pool max|max_mean] [--threads N] [--malloc keep|default] [--device cpu|cuda]
        [--torch-search]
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

from semkp.models import build_backbone
from semkp.memory import keep_freed_memory

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def toy_animal(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) float32 metres on the surface of a cow-sized blob (body 1.5 m, legs 0.7 m).

    y runs along the animal (head at -y), z up, as in docs/RIG.md; area-weighted sampling of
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


def _times(fn, repeat, warmup=1, sync=lambda: None):
    """(median wall, min wall, median CPU) seconds of fn().

    On a busy machine the min wall time, and with one thread the CPU time (user + sys of
    this process), are the better estimates of what a quiet machine would show.
    """
    for _ in range(warmup):
        fn()
    sync()
    ts, cpu = [], []
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        t = time.perf_counter()
        fn()
        sync()
        ts.append(time.perf_counter() - t)
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return float(np.median(ts)), float(np.min(ts)), float(np.median(cpu))


def run_one(n: int, batch: int, repeat: int, width: float, torch_search: bool, device: str,
            pool: str = "max") -> dict:
    import torch
    from scipy.spatial import cKDTree

    from semkp.models import sampling

    dev = torch.device(device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    torch.manual_seed(0)
    model = build_backbone("pointnet2", "paper", out_channels=6, width=width, pool=pool).to(dev)
    pre = model.make_precompute()
    pts_np = np.stack([toy_animal(n, seed=s) for s in range(batch)])
    pts = torch.from_numpy(pts_np).to(dev)
    target = torch.rand(batch, n, 6, device=dev)
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    res = {"n": n, "batch": batch}

    def step(nb):
        opt.zero_grad(set_to_none=True)
        loss = torch.nn.functional.mse_loss(model(pts, nb), target)
        loss.backward()
        opt.step()

    # memory first, before the timings below raise the process's peak
    nbrs = {k: v.to(dev) for k, v in pre(pts_np).items()}
    model.train()
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
        step(nbrs)
        res["peak_mb"] = (torch.cuda.max_memory_allocated() - base) / 2**20
    else:
        with open("/proc/self/statm") as f:
            rss_now = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024  # KiB
        step(nbrs)
        res["peak_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_now) / 1024

    # the CPU pipeline, whole and by part (one cloud after another, as the collate does)
    res["search"] = _times(lambda: pre(pts_np), repeat)
    parts = {"fps": 0.0, "ball": 0.0, "3nn": 0.0}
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
        res["search_torch"] = _times(lambda: pre.torch(pts), max(1, repeat // 2), sync=sync)

    res["train"] = _times(lambda: step(nbrs), repeat, sync=sync)
    res["train_total"] = _times(lambda: step(None), repeat, sync=sync)
    model.eval()
    one = pts[:1]
    with torch.no_grad():
        res["infer"] = _times(lambda: model(one), repeat, sync=sync)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[8192, 20000])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--width", type=float, default=1.0)
    ap.add_argument("--pool", choices=["max", "max_mean"], default="max",
                    help="how each ball is pooled (conf/backbone/pointnet2.yaml: pool)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--device", default="cpu", help="cpu | cuda (the model and tensors; the "
                    "CPU search stays on CPU, --torch-search then times the on-device one)")
    ap.add_argument("--torch-search", action="store_true",
                    help="also time the PyTorch search ops (on CPU ~20x slower than fpsample/scipy)")
    ap.add_argument("--malloc", choices=["keep", "default"], default="keep",
                    help="keep: glibc keeps freed memory (keep_freed_memory); default: glibc's")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # "n,batch": child process
    args, _ = ap.parse_known_args()  # run_all.py passes its own arguments to every script
    if args.threads:
        import torch
        torch.set_num_threads(args.threads)
    if args.one:
        if args.malloc == "keep":
            keep_freed_memory()
        n, b = map(int, args.one.split(","))
        print(json.dumps(run_one(n, b, args.repeat, args.width, args.torch_search, args.device, args.pool)))
        return

    import torch
    rows = []
    for n in args.points:
        for b in args.batch:
            cmd = [sys.executable, __file__, "--one", f"{n},{b}", "--repeat", str(args.repeat),
                   "--width", str(args.width), "--pool", args.pool, "--threads", str(args.threads),
                   "--device", args.device,
                   "--malloc", args.malloc]
            cmd += ["--torch-search"] if args.torch_search else []
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))
    print(f"PointNet++ width {args.width}, pool {args.pool}, on {args.device}: torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads, {os.cpu_count()} cores, malloc {args.malloc}, load "
          f"average {os.getloadavg()[0]:.1f} at the end. Seconds as median (min) [CPU] of "
          f"{args.repeat}; one "
          f"process per row; peak memory = {'CUDA max_memory_allocated' if args.device != 'cpu' else 'maxrss'}"
          f" delta over one train step.\n")
    head = ["points", "batch", "search CPU s", "fps / ball / 3-NN s", "train step s (nbrs given)",
            "train step s (search in forward)", "search share", "inference 1 scan s", "peak train MB"]
    if args.torch_search:
        head.insert(4, "search torch s")
    fmt = lambda t: f"{t[0]:.3f} ({t[1]:.3f}) [{t[2]:.3f}]"
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        share = r["search"][0] / (r["search"][0] + r["train"][0])
        cells = [r["n"], r["batch"], fmt(r["search"]), f"{r['fps']:.3f} / {r['ball']:.3f} / {r['3nn']:.3f}",
                 fmt(r["train"]), fmt(r["train_total"]), f"{100 * share:.0f} %", fmt(r["infer"]),
                 f"{r['peak_mb']:.0f}"]
        if args.torch_search:
            cells.insert(4, fmt(r["search_torch"]))
        print("| " + " | ".join(map(str, cells)) + " |")


if __name__ == "__main__":
    main()
