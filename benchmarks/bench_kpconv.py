"""KPConv backbone speed and memory (a measurement, not a test).

    python benchmarks/bench_kpconv.py                       # 8192/20000 points, batch 1/4
    python benchmarks/bench_kpconv.py --points 20000 --batch 1 --profile

Each (points, batch) case runs in a fresh subprocess so its peak RSS is its own. The
cloud is cattle-sized: points uniform by area on an ellipsoid 2.0 x 0.7 x 1.3 m (at 20000
points their mean nearest-neighbour spacing is ~8 mm; real scans are ~7 mm, i.e. a
little denser, so fewer level-0 cells: this cloud is the harder case).

Columns:
- nbrs: the whole neighbourhood pipeline for the batch (`make_precompute()` on CPU:
  grid pyramid, radius neighbours, pools, upsampling indices), median.
- train step: forward + backward + SGD(momentum) step on precomputed neighbourhoods
  (as in training, where DataLoader workers compute them in parallel), median.
- infer/scan: eval-mode forward of one scan *including* its neighbourhoods, median; at
  batch 4 the batch's time divided by 4.
- peak mem: CPU: the subprocess's peak RSS (getrusage ru_maxrss) minus its RSS just
  before the first train step, i.e. what training adds over model, data and
  neighbourhoods (activations, gradients, momentum buffers, allocator slack); CUDA:
  torch.cuda.max_memory_allocated (everything on the device).
- saved: bytes autograd keeps for backward in one train step (saved_tensors_hooks,
  unique storages, parameters excluded): the activation memory the design controls.
- nbr share: nbrs / (nbrs + train step): the part of a training step's work spent
  in neighbourhood search if it were not hidden in DataLoader workers.
- nbrs CPU, train CPU: process CPU seconds (all threads) of the same medians. On a
  shared machine wall times swell with other people's load; with --threads 1 the CPU
  seconds stay close to what the wall time would be on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from semkp.models import build_backbone
from semkp.shapes import ellipsoid_cloud

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _median_time(fn, repeats: int) -> tuple[float, float]:
    """Median wall and process-CPU seconds of fn() (CPU time: all threads together)."""
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def run_case(n: int, batch: int, width: int, repeats: int, device: str, profile: bool) -> dict:
    import torch


    torch.manual_seed(0)
    dev = torch.device(device)
    net = build_backbone("kpconv", "paper", out_channels=6, first_features=width).to(dev)
    pre = net.make_precompute()
    pts_np = np.stack([ellipsoid_cloud(n, seed=s) for s in range(batch)])
    pts = torch.from_numpy(pts_np).to(dev)
    target = torch.rand(batch, n, 6, device=dev)
    opt = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9)

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize()

    t_nbrs, c_nbrs = _median_time(lambda: pre(pts_np), max(repeats, 5))
    nbrs = {k: v.to(dev) for k, v in pre(pts_np).items()}

    def step():
        loss = (net(pts, nbrs) - target).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sync()

    rss0 = _rss_bytes()
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    step()  # warm-up (allocates gradients and momentum buffers: counted in peak mem)
    t_train, c_train = _median_time(step, repeats)
    peak = (
        torch.cuda.max_memory_allocated()
        if dev.type == "cuda"
        else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - rss0
    )

    # Parameters saved for backward exist anyway: count activations only.
    seen = {(p.untyped_storage().data_ptr(), p.device) for p in net.parameters()}
    saved = [0]

    def pack(t):
        key = (t.untyped_storage().data_ptr(), t.device)
        if key not in seen:
            seen.add(key)
            saved[0] += t.untyped_storage().nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        loss = (net(pts, nbrs) - target).pow(2).mean()
    loss.backward()
    opt.zero_grad(set_to_none=True)

    net.eval()
    one = pts_np[:1] if batch == 1 else pts_np

    def infer():
        with torch.no_grad():
            net(torch.from_numpy(one).to(dev))
        sync()

    infer()
    t_infer = _median_time(infer, repeats)[0] / len(one)
    net.train()

    levels = [int(v.shape[0]) for k, v in sorted(nbrs.items()) if k.startswith("points_")]
    prof = None
    if profile:
        from torch.profiler import ProfilerActivity, profile as tprof

        with tprof(activities=[ProfilerActivity.CPU]) as p:
            step()
        prof = p.key_averages().table(sort_by="self_cpu_time_total", row_limit=15)
    return dict(
        points=n, batch=batch, width=width, device=device, threads=torch.get_num_threads(),
        nbrs_s=t_nbrs, train_s=t_train, nbrs_cpu=c_nbrs, train_cpu=c_train, infer_s=t_infer,
        peak_bytes=int(peak),
        saved_bytes=int(saved[0]), levels=levels,
        params=sum(p.numel() for p in net.parameters()), profile=prof,
    )


def _table(rows: list[dict]) -> str:
    head = ("| points | batch | level sizes (batch) | nbrs (s) | train step (s) | infer/scan (s) "
            "| peak mem (MiB) | saved (MiB) | nbr share | nbrs CPU (s) | train CPU (s) |")
    out = [head, "|" + "---|" * 11]
    for r in rows:
        share = r["nbrs_s"] / (r["nbrs_s"] + r["train_s"])
        out.append(
            f"| {r['points']} | {r['batch']} | {' / '.join(map(str, r['levels']))} | "
            f"{r['nbrs_s']:.3f} | {r['train_s']:.3f} | {r['infer_s']:.3f} | "
            f"{r['peak_bytes'] / 2**20:.0f} | {r['saved_bytes'] / 2**20:.0f} | {share:.0%} | "
            f"{r['nbrs_cpu']:.3f} | {r['train_cpu']:.3f} |"
        )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, nargs="+", default=[8192, 20000])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--width", type=int, default=128, help="first_features (KPConv: 128)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--device", default="cuda" if _cuda() else "cpu")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--profile", action="store_true", help="print the top ops of one train step")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)  # child mode
    a = ap.parse_args(argv)
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    if a.one:
        print(json.dumps(run_case(a.points[0], a.batch[0], a.width, a.repeats, a.device, a.profile)))
        return 0
    rows = []
    for n in a.points:
        for b in a.batch:
            cmd = [sys.executable, __file__, "--one", "--points", str(n), "--batch", str(b),
                   "--width", str(a.width), "--repeats", str(a.repeats), "--device", a.device,
                   "--threads", str(a.threads)] + (["--profile"] if a.profile else [])
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                print(res.stderr, file=sys.stderr)
                return res.returncode
            rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
            if rows[-1]["profile"]:
                print(f"## {n} points, batch {b}\n{rows[-1]['profile']}")
    r0 = rows[0]
    print(f"KPConv, first_features={a.width} ({r0['params'] / 1e6:.1f} M parameters), "
          f"{r0['device']}, {r0['threads']} torch threads, first grid 2 cm\n")
    print(_table(rows))
    return 0


def _cuda() -> bool:
    try:
        import torch

        return torch.cuda.is_available()
    except ImportError:
        return False


if __name__ == "__main__":
    raise SystemExit(main())
