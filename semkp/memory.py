"""Process-wide memory setting that matters for speed on small CPU machines."""
from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters


def keep_freed_memory(limit: int = 1 << 30) -> bool:
    """Ask glibc to keep freed memory (blocks up to `limit` bytes) for reuse; True if set,
    False where mallopt is not available (not glibc).

    By default glibc serves large arrays with mmap and returns them to the OS when freed,
    so each training step or augmented sample page-faults its activations back in:
    measured here, ~600 faults and 2..4 ms of a 5 ms augmentation
    (benchmarks/bench_augment.py), and 1.34 -> 0.88 s for a PointNet++ train step
    (benchmarks/bench_pointnet2.py). Called by semkp.train and in DataLoader workers.
    """
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    ok = mallopt(M_MMAP_THRESHOLD, int(limit)) == 1
    return (mallopt(M_TRIM_THRESHOLD, int(limit)) == 1) and ok
