"""Synthetic multi-depth-camera cattle scans: the embedded default data set.

A simulator of the real 17-camera D435 rig (docs/RIG.md): procedural cattle
(`body`, `params`, `loft`), the rig (`rig`), data collections: a build, a calibration, sensor
conditions and a population each (`collection`), the race
(`scene`), the depth sensor (`sensor`), the real pipeline's filters (`filters`), whole
scans and cohorts on disk (`generate`), PNG renders (`render`), realism statistics
(`realism`) and the cache of generated data sets (`cache`). Configured by
conf/synthetic/*.yaml (`config`).
"""
from semkp.synthetic.cache import default_cache_dir, ensure_synthetic
from semkp.synthetic.config import GeneratorConfig, load_preset, parse_config
from semkp.synthetic.generate import (SyntheticScan, generate_cohort, generate_dataset,
                                      synthesize_scan)
from semkp.synthetic.collection import Collection, draw_collection

__all__ = ["ensure_synthetic", "default_cache_dir", "GeneratorConfig", "load_preset",
           "parse_config", "SyntheticScan", "generate_cohort", "generate_dataset",
           "synthesize_scan", "Collection", "draw_collection"]
