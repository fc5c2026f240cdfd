"""Point-cloud backbones: (B, n, 3) points -> (B, n, m) per-point heat (docs/CONTRACTS.md)."""
from .pointnet2 import PointNet2, PointNet2Neighbourhoods

# KPConv (semkp/models/kpconv.py) is exported here by its own change.
__all__ = ["PointNet2", "PointNet2Neighbourhoods"]
