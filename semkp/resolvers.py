"""OmegaConf resolvers the configs use, registered when `semkp` is imported.

`${seed_list:N}`: the sweep list "1,2,...,N" of `seeds=N` (conf/experiment/sweep_base.yaml).
A value that is not a positive integer stops the multirun before its first job, with the
key named, instead of becoming a seed called "seeds_must_be..." in every job.

`${equal_step_epochs:EQUAL,EPOCHS,REFERENCE,N_TRAIN}`: the sampling study's epochs per
training-set size (conf/experiment/sampling_study.yaml).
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


def equal_step_epochs(equal_steps, epochs, reference, n_train) -> int:
    """Epochs for a training subset of `n_train` scans (the sampling study).

    equal_steps false: `epochs`, as the paper (the same epochs at every size). True: as
    many optimiser steps as `epochs` over `reference` scans, i.e.
    round(epochs * reference / n_train), at least `epochs`; n_train null (the whole
    split) gives `epochs`. So a 50-scan model is not compared after a fifth of the steps.
    """
    epochs, reference = int(epochs), int(reference)
    if epochs < 1 or reference < 1:
        raise ValueError(f"equal_step_epochs: epochs ({epochs}) and reference scans ({reference}) "
                         f"must be positive")
    equal = str(equal_steps).lower()
    if equal not in ("true", "false"):
        raise ValueError(f"sampling.equal_steps={equal_steps}: must be true or false")
    if equal == "false" or n_train is None:
        return epochs
    n = int(n_train)
    if n < 1:
        raise ValueError(f"split.n_train={n_train}: must be a positive number of scans")
    return max(epochs, round(epochs * reference / n))


def register() -> None:
    if not OmegaConf.has_resolver("seed_list"):
        OmegaConf.register_new_resolver("seed_list", seed_list)
    if not OmegaConf.has_resolver("equal_step_epochs"):
        OmegaConf.register_new_resolver("equal_step_epochs", equal_step_epochs)
