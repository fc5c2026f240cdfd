"""Point-cloud backbones: (B, n, 3) points -> (B, n, m) per-point heat (docs/CONTRACTS.md)."""
from .kpconv import KPConvNet
from .kpconv_ops import KPConvPrecompute
from .pointnet2 import PointNet2, PointNet2Neighbourhoods

__all__ = ["KPConvNet", "KPConvPrecompute", "PointNet2", "PointNet2Neighbourhoods"]
