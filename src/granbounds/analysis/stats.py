"""Statistics of the contact fields (sec. 6 of the paper): one module for every statistic.

Group averages of the relative displacements and forces (sec. 6.2, eq. 26) are
:mod:`.groups`; correlation functions and lengths of the fluctuations (sec. 6.3, eq. 27)
:mod:`.correlations`; the finite-size study of the lengths :mod:`.finite_size`.
"""

from .correlations import (
    MAX_GRID,
    VANISHING,
    Correlations,
    PairCorrelation,
    correlation_length,
    correlations,
    pair_correlation,
    required_particles,
)
from .finite_size import finite_size_study, finite_size_summary, power_law_fit
from .groups import (
    NULL_PREDICTION,
    GroupAverages,
    amplitude,
    contact_fields_3d,
    group_averages,
    loading_axis,
    meridional_frame,
    orientation_bins,
    orientation_edges,
)
from .statistics_common import StatisticsError, loadings_3d

__all__ = [
    "MAX_GRID",
    "NULL_PREDICTION",
    "VANISHING",
    "Correlations",
    "GroupAverages",
    "PairCorrelation",
    "StatisticsError",
    "amplitude",
    "contact_fields_3d",
    "correlation_length",
    "correlations",
    "finite_size_study",
    "finite_size_summary",
    "group_averages",
    "loading_axis",
    "loadings_3d",
    "meridional_frame",
    "orientation_bins",
    "orientation_edges",
    "pair_correlation",
    "power_law_fit",
    "required_particles",
]
