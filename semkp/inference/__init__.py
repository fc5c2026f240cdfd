"""The inference path: a checkpoint -> a Predictor -> keypoints, and the two commands on it.

- `predictor`: checkpoints (`resolve_checkpoint`, `read_checkpoint`), `load_model` ->
  `Predictor`, the rows a model sees (`input_rows`) and the low-confidence threshold;
- `keypoints`: heat -> keypoints, confidence and errors in cm (`keypoint_errors_cm`,
  the one error function; training's test metrics use it too, through `metrics`), by
  `argmax`, `refined` or `shape` (the checkpoint's semkp.shape decoder; `auto` picks it
  where there is one);
- `metrics`: `KeypointError`, the torchmetrics object of training's keypoint metrics;
- `tta`: test-time augmentation, K views of one scan (`predict_views`);
- `uncertainty`: is the heat a usable uncertainty (`auroc`, `low_confidence_threshold`,
  `keypoint_spread`);
- `predict`: `python -m semkp.inference.predict`, scans -> keypoints (CSV, JSON, PLY, PNG);
- `evaluate`: `python -m semkp.inference.evaluate`, a model on an annotated cohort.

The two commands are imported from their modules (`from semkp.inference.predict import
predict_path`), not from here: this file does not import them, so `python -m` runs each
once, as __main__ only. semkp.robustness and semkp.annotate build on this package; it
imports neither.
"""
from semkp.inference.keypoints import (DEFAULT_RADIUS, METHOD_CHOICES, METHODS, argmax_keypoints,
                                       confidence, extract_keypoints, keypoint_errors_cm,
                                       peak_index, refined_keypoints, resolve_method)
from semkp.inference.uncertainty import (BAD_ERROR_CM, FLAG_RECALL, auroc, keypoint_spread,
                                         low_confidence_threshold)
from semkp.inference.predictor import (DEFAULT_LOW_CONFIDENCE, DEFAULT_N_POINTS, Predictor,
                                       input_rows, load_model, low_confidence_of, model_line,
                                       parse_low_confidence, read_checkpoint, resolve_checkpoint,
                                       resolve_device, update_checkpoint_meta)
from semkp.inference.metrics import KeypointError
from semkp.inference.tta import predict_views

__all__ = ["DEFAULT_RADIUS", "METHOD_CHOICES", "METHODS", "resolve_method", "update_checkpoint_meta", "argmax_keypoints", "confidence", "extract_keypoints",
           "keypoint_errors_cm", "peak_index", "refined_keypoints", "BAD_ERROR_CM",
           "FLAG_RECALL", "auroc", "keypoint_spread", "low_confidence_threshold",
           "DEFAULT_LOW_CONFIDENCE", "DEFAULT_N_POINTS", "Predictor", "input_rows", "load_model",
           "low_confidence_of", "model_line", "parse_low_confidence", "read_checkpoint",
           "resolve_checkpoint", "resolve_device", "KeypointError", "predict_views"]
