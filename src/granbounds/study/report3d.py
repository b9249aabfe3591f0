"""Deprecated path.

The 3D study is the one study of :mod:`granbounds.study.report` for a 3D grid.

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "reproduce_3d": "study.report",
        "QUICK_3D": "study.report",
        "FULL_3D": "study.report",
        "FS_GAMMA": "study.report",
        "FIG_LAMBDA": "study.report",
        "PAPER_N_REQUIRED_3D": "study.report",
        "GROUP_LOADINGS": "study.report",
        "GROUP_BINS": "study.report",
        "displacement_correlation": "study.report",
        "pair_correlation_3d": "study.report",
        "_cached_json": "study.report",
        "group_average_study": "study.report",
        "finite_size_study_3d": "study.report",
        "self_consistent_size": "study.report",
        "voigt_table": "study.report",
        "correlation_table": "study.report",
        "group_average_section": "study.report",
        "render_report_3d": "study.report",
    },
)
