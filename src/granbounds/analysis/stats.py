"""Statistics of the contact fields: group averages (sec. 6.2) and correlations (sec. 6.3).

Group averages (eq. 26)
    Contacts are grouped by the orientation ``theta`` of their normal in ``[0, pi)`` (a
    contact and its reverse ``q -> p`` have normals ``n`` and ``-n``, the same group; the
    normal and tangential components ``Delta.n``, ``Delta.t``, ``f.n``, ``f.t`` do not change
    under the reversal).  Per group the mean normal and tangential relative displacement and
    force are compared with the generalised uniform fields ``Delta = zeta E l`` and
    ``f = xi sigma h`` (eq. 26), with ``zeta`` and ``xi`` fitted separately for the normal
    and the tangential components.

    In 3D (spheres) contacts are grouped by the angle ``theta`` in ``[0, pi/2]`` between the
    contact normal and the principal axis ``a`` of an axisymmetric loading (the normal taken
    as ``+-n`` with ``n . a >= 0``: a contact and its reverse are one group), in groups of
    equal solid angle, i.e. of equal width in ``cos theta``; the tangential component is the
    meridional one, along ``e_theta``.  The 3D uniform-stress field is the minimum-norm
    equilibrated force field (weights ``kn``, :mod:`granbounds.network.statics`): there are no
    polygon vectors ``h`` in 3D.  Both dimensions share the binning rule (groups of equal
    measure on the sphere of directions ``S^(d-1)``), the group means and the fits.

Correlations (eq. 27)
    ``rho(r) = <w(x) . w(x + r)> / <w . w>`` over pairs of nodes at periodic (minimum
    image) distance ``r``, for the displacement fluctuations ``u`` over particles and the
    force-potential fluctuations ``phi`` over polygon centres, and the correlation length
    ``L = integral of rho dr``.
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
