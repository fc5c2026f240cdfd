"""Keypoints that form an animal: a shape model of the keypoint configuration and the
decoder that uses it.

- `model`: ShapeModel, a Gaussian over keypoint shapes invariant to where the animal
  stands, which way it faces (yaw) and its size; mirror-symmetric by the schema's flip
  permutation. Fitted on annotations (`fit`).
- `decode`: the exact minimum of -log heat + weight * d2 / 2 over heat modes per keypoint
  (branch and bound), a keypoint without heat support placed from the others, then the
  sub-point refinement; the chosen configuration's energy is the scan's plausibility.
- `settings`: DecoderSettings, the decoder's knobs as the checkpoint stores them.
- `fit`: fitting from annotations (a training split, a folder of CSVs) and choosing the
  decoder's weight on validation scans.
"""
from semkp.shape.decode import Decoded, ShapeDecoder, configuration_energy, decode_scan
from semkp.shape.model import ShapeModel
from semkp.shape.settings import DecoderSettings

__all__ = ["Decoded", "DecoderSettings", "ShapeDecoder", "ShapeModel", "configuration_energy", "decode_scan"]
