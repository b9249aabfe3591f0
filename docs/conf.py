"""Sphinx configuration for the granbounds documentation.

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` (what ``.ci/run``
runs).  The API pages are generated from the numpydoc docstrings by autosummary.
"""

import importlib.util
import os
import sys

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "src")))

import granbounds  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))

project = "granbounds"
author = "the granbounds developers"
copyright = "the granbounds developers"  # noqa: A001
release = granbounds.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]

# numpydoc-style docstrings through napoleon (no extra dependency)
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True
napoleon_preprocess_types = False

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {
    "members": True,
    "undoc-members": False,
    "show-inheritance": False,
    "member-order": "bysource",
}
autodoc_typehints = "none"
autodoc_class_signature = "mixed"
# optional extras: document their modules even where the extra is not installed
autodoc_mock_imports = [
    m
    for m in (
        "dask",
        "distributed",
        "sksparse",
        "meshio",
        "cholespy",
        "cvxopt",
        "pyamg",
        "pymetis",
    )
    if importlib.util.find_spec(m) is None
]

templates_path = ["_templates"]
exclude_patterns = ["_build"]
default_role = "code"
nitpicky = False

html_theme = "alabaster"
html_theme_options = {
    "description": "Bounds on the elastic moduli of bonded granular assemblies",
    "fixed_sidebar": True,
    "page_width": "1100px",
    "sidebar_width": "240px",
}
html_static_path = []
html_title = f"granbounds {release}"

mathjax3_config = {
    "tex": {
        "macros": {
            "bm": [r"\boldsymbol{#1}", 1],
            "tr": r"\operatorname{tr}",
        }
    }
}


# autosummary cuts a summary at the first ". ", also inside an inline literal such as
# ``e . C . e`` (its check for broken markup re-parses the whole stanza, so it never fires):
# keep the first stanza whole in that case.
def _patch_autosummary_summary():
    from sphinx.ext import autosummary

    original = autosummary.extract_summary
    # "(sec. 4.1)", "eqs. 21, 24": not the end of a sentence
    autosummary.WELL_KNOWN_ABBREVIATIONS = (
        *autosummary.WELL_KNOWN_ABBREVIATIONS,
        "sec.",
        "secs.",
        "eq.",
        "eqs.",
        "Fig.",
        "Figs.",
    )

    def extract_summary(doc, settings):
        summary = original(doc, settings)
        if summary.count("``") % 2:
            stanza = []
            for line in doc:
                if not line.strip():
                    if stanza:
                        break
                    continue
                stanza.append(line.strip())
            summary = " ".join(stanza)
        return summary

    autosummary.extract_summary = extract_summary


_patch_autosummary_summary()


# The module pages of the API reference: every public module of the package (no leading
# underscore, not the command line), in the order of the pipeline where known, then any other
# in alphabetical order, so that a module added or moved needs no edit here.
PIPELINE = [
    "core",
    "cell",
    "crossings",
    "assembly",
    "npzfile",
    "files",
    "tensors",
    "lattice",
    "limits",
    "contact_laws",
    "prestress",
    "jamming",
    "equilibrium",
    "pressurised",
    "exchange",
    "network",
    "form",
    "springs",
    "blocks",
    "particles",
    "exact",
    "solve",
    "weak",
    "rigidity",
    "cg",
    "statics",
    "wrenches",
    "multigrid",
    "planar",
    "faces",
    "potentials",
    "triangulation",
    "packing",
    "dem",
    "spatial",
    "packing3d",
    "analysis",
    "moduli",
    "problem",
    "pipeline",
    "upper",
    "lower",
    "results",
    "rotation",
    "effective_medium",
    "bounds",
    "sides",
    "certificates",
    "stats",
    "groups",
    "correlations",
    "finite_size",
    "study",
    "sweep",
    "records",
    "backends",
    "plan",
    "report",
    "run",
    "document",
    "findings",
    "tables",
    "statistics3d",
    "progress",
    "plot",
    "errors",
]


def _deprecated(name):
    import importlib

    doc = importlib.import_module(name).__doc__ or ""
    return doc.startswith("Deprecated path.")


def _public_modules():
    import pkgutil

    names = []
    for info in pkgutil.walk_packages(granbounds.__path__, "granbounds."):
        parts = info.name.split(".")[1:]
        if any(p.startswith("_") for p in parts) or parts[0] == "cli":
            continue
        if _deprecated(info.name):  # old paths of moved names: no page of their own
            continue
        names.append(info.name)

    def key(name):
        parts = name.split(".")[1:]
        rank = [
            next((i for i, p in enumerate(PIPELINE) if part == p), len(PIPELINE)) for part in parts
        ]
        return (rank, name)

    return sorted(names, key=key)


def _write_module_list():
    lines = [
        ".. This file is written by conf.py at every build: do not edit.",
        "",
        "Modules",
        "=======",
        "",
        "Every public module, in the order of the pipeline.",
        "",
        ".. autosummary::",
        "   :toctree: generated",
        "   :template: autosummary/module.rst",
        "",
    ]
    lines += [f"   {name}" for name in _public_modules()]
    text = "\n".join(lines) + "\n"
    path = os.path.join(HERE, "api", "modules.rst")
    old = open(path).read() if os.path.exists(path) else None
    if old != text:  # keep the mtime, so incremental builds stay incremental
        with open(path, "w") as fh:
            fh.write(text)


_write_module_list()
