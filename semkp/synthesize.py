"""`python -m semkp.synthesize`: generate the synthetic data set (conf/synthesize.yaml).

With `out=DIR`, writes DIR/<cohort>/{clouds,annotations,preprocessed_data,renders}/;
without, fills the cache that `semkp.train` reads (ensure_synthetic). Same seed, same
files; n_jobs does not change the results. Exits 1 with one line on a bad config.
"""
from __future__ import annotations

import sys

import hydra

from semkp.errors import SemkpError


def main(cfg) -> int:
    """Hydra entry point body; returns the exit status."""
    from semkp.synthetic import ensure_synthetic, generate_dataset, parse_config

    log = lambda s: print(s, file=sys.stderr)
    try:
        g = parse_config(cfg.synthetic)
        if cfg.n_jobs is None or int(cfg.n_jobs) == 0:
            raise SemkpError(f"n_jobs must be a non-zero integer, got {cfg.n_jobs!r}")
        if cfg.out is None:
            if cfg.render:
                raise SemkpError("render=true needs out=DIR (the cache holds no renders)")
            root = ensure_synthetic(g, cfg.cache_dir, n_jobs=int(cfg.n_jobs),
                                    progress=bool(cfg.progress), log=log)
        else:
            root = generate_dataset(g, cfg.out, n_jobs=int(cfg.n_jobs), render=bool(cfg.render),
                                    progress=bool(cfg.progress), preprocess=bool(cfg.preprocess),
                                    overwrite=bool(cfg.overwrite), log=log)
    except SemkpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"synthetic data set: {root}")
    return 0


_status = {"rc": 0}


@hydra.main(version_base="1.3", config_path="../conf", config_name="synthesize")
def _app(cfg) -> None:
    _status["rc"] = main(cfg)


if __name__ == "__main__":
    _app()
    sys.exit(_status["rc"])
