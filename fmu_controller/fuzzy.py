"""The fuzzy core in one namespace: sets, grid rule bases, type reduction, adaptive systems."""

from .approximator import AdaptiveFuzzySystem
from .membership import (
    GaussianMeanPartition,
    GaussianPartition,
    Partition,
    TrapezoidPartition,
    gaussian_partition,
    make_partition,
    triangular_partition,
)
from .rulebase import GridRuleBase
from .type_reduction import EXACT_METHODS, METHODS, type_reduce, type_reduce_ends

__all__ = [
    "AdaptiveFuzzySystem",
    "EXACT_METHODS",
    "GaussianMeanPartition",
    "GaussianPartition",
    "GridRuleBase",
    "METHODS",
    "Partition",
    "TrapezoidPartition",
    "gaussian_partition",
    "make_partition",
    "triangular_partition",
    "type_reduce",
    "type_reduce_ends",
]
