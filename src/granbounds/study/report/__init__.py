"""A whole study into one directory, and its report: the paper's sec. 6 in 2D, and in 3D.

:func:`~.run.reproduce` runs the study of the grid's dimension (:mod:`.run`): the sweep, the
figures, the statistics and ``report.md`` (:mod:`.document`, sections by dimension), with
the paper's findings measured from the data (:mod:`.findings`), the 3D statistics
(:mod:`.statistics3d`) and Fig. 3 with rotation (:mod:`.rotation`).
"""

from .document import group_average_section, render_report, rotation_section, write_report
from .findings import (
    FAR_TIGHTER,
    LENGTH_FACTOR,
    NARROW_GAP,
    PAPER_L_BOX,
    PAPER_L_PHI,
    PAPER_L_U,
    PAPER_N,
    PAPER_N_REQUIRED_2D,
    findings,
    gaps,
)
from .rotation import ROTATION_GAMMA, ROTATION_LAMBDA, rotation_study
from .run import (
    COMPRESSION,
    FIG_GAMMA,
    FIG_LAMBDA,
    FULL,
    FULL_3D,
    QUICK,
    QUICK_3D,
    SHEAR,
    Study,
    reproduce,
    reproduce_3d,
)
from .statistics3d import (
    FS_GAMMA,
    GROUP_BINS,
    GROUP_LOADINGS,
    PAPER_N_REQUIRED_3D,
    _cached_json,
    displacement_correlation,
    finite_size_study_3d,
    group_average_study,
    pair_correlation_3d,
    self_consistent_size,
)
from .tables import (
    amplitudes_table,
    correlation_table,
    findings_table,
    finite_size_summary_table,
    finite_size_table,
    moduli_table,
    voigt_table,
)

#: the 3D report is the one report of a 3D grid
render_report_3d = render_report

__all__ = [
    "COMPRESSION",
    "FAR_TIGHTER",
    "FIG_GAMMA",
    "FIG_LAMBDA",
    "FS_GAMMA",
    "FULL",
    "FULL_3D",
    "GROUP_BINS",
    "GROUP_LOADINGS",
    "LENGTH_FACTOR",
    "NARROW_GAP",
    "PAPER_L_BOX",
    "PAPER_L_PHI",
    "PAPER_L_U",
    "PAPER_N",
    "PAPER_N_REQUIRED_2D",
    "PAPER_N_REQUIRED_3D",
    "QUICK",
    "QUICK_3D",
    "ROTATION_GAMMA",
    "ROTATION_LAMBDA",
    "SHEAR",
    "Study",
    "_cached_json",
    "amplitudes_table",
    "correlation_table",
    "displacement_correlation",
    "finite_size_study_3d",
    "finite_size_summary_table",
    "finite_size_table",
    "findings",
    "findings_table",
    "gaps",
    "group_average_section",
    "group_average_study",
    "moduli_table",
    "pair_correlation_3d",
    "render_report",
    "render_report_3d",
    "reproduce",
    "reproduce_3d",
    "rotation_section",
    "rotation_study",
    "self_consistent_size",
    "voigt_table",
    "write_report",
]
