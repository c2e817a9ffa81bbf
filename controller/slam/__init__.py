"""Hector-style 2D SLAM (docs/design.md §5; Kohlbrecher et al. 2011; tu-darmstadt-ros-pkg/hector_slam).

Modules, one job each: ``grid`` (log-odds cell rules, multi-resolution grids, ray casting),
``interp`` (bilinear occupancy and gradient), ``matcher`` (Gauss–Newton, coarse to fine),
``scan`` (``LaserScan`` and its beam filter), ``processor``
(``SlamProcessor.update(scan, pose_hint)``) with ``config`` (``SlamConfig``),
``se2`` (pose algebra); beyond the Gauss–Newton basin: ``extrapolator`` (the guess and window
without a prior), ``correlative`` and ``branch_bound`` (window searches), ``recovery`` (the gap
and recovery searches' decisions), ``deferred`` (unclear gap decisions kept as hypotheses);
``logs`` (log readers, the only file I/O), ``metrics`` (the Freiburg relation error); loop closure behind the matcher:
``submaps``, ``pose_graph``, ``loop_closure`` (``LoopCloser``; docs/slam.md, "Loop closure").
"""

from .config import SlamConfig
from .grid import GridLevel, LogOddsRules, MultiResolutionMap
from .interp import interpolate
from .matcher import MatchResult, match
from .metrics import RelationError, relation_error, relation_errors
from .processor import (
    BeamStats,
    LaserScan,
    SlamProcessor,
    SlamResult,
    valid_beams,
)
from .se2 import compose, relative, velocity_delta

__all__ = [
    "BeamStats", "GridLevel", "LaserScan", "LogOddsRules", "MatchResult", "MultiResolutionMap",
    "RelationError", "SlamConfig", "SlamProcessor", "SlamResult", "compose", "interpolate",
    "match", "relation_error", "relation_errors", "relative", "valid_beams", "velocity_delta",
]
