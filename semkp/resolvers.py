"""OmegaConf resolvers the configs use, registered when `semkp` is imported.

`${seed_list:N}`: the sweep list "1,2,...,N" of `seeds=N` (conf/experiment/sweep_base.yaml).
A value that is not a positive integer stops the multirun before its first job, with the
key named, instead of becoming a seed called "seeds_must_be..." in every job.
"""
from __future__ import annotations

from omegaconf import OmegaConf


def seed_list(n) -> str:
    """'1,2,...,n' for a positive integer n (an int, or a string of one)."""
    try:
        count = int(str(n))
    except ValueError:
        count = 0
    if count < 1 or str(count) != str(n).strip():
        raise ValueError(f"seeds={n}: must be a positive integer (seeds=3 runs seeds 1,2,3; "
                         f"seed=7,8 gives any list)")
    return ",".join(str(i) for i in range(1, count + 1))


def register() -> None:
    if not OmegaConf.has_resolver("seed_list"):
        OmegaConf.register_new_resolver("seed_list", seed_list)
