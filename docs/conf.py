"""Sphinx configuration of the bdi_ppl documentation (``make docs``; warnings are errors)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
# the tutorials run in their own kernels, which import the checkout's packages (bdi_ppl, paper_figures) the same way
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
os.environ.setdefault("MUJOCO_GL", "egl")

project = "bdi_ppl"
author = "bdi_ppl developers"
copyright = "2026, bdi_ppl developers"
release = "0.1.0"

extensions = [
    "myst_nb",  # MyST markdown pages and executed MyST notebooks (the tutorials)
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]

source_suffix = {".md": "myst-nb", ".rst": "restructuredtext"}
# the repo's own notes beside the site are not pages of it
exclude_patterns = ["_build", "figures/*.md", "README.md", "**/.ipynb_checkpoints"]

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# tutorials execute in every build (a fresh clone has no cache); a cell that raises fails the build
nb_execution_mode = "cache"
nb_execution_cache_path = str(Path(__file__).parent / "_build" / ".jupyter_cache")
nb_execution_raise_on_error = True
nb_execution_timeout = 600
nb_merge_streams = True

autodoc_default_options = {"members": True, "show-inheritance": False, "member-order": "bysource"}
autodoc_typehints = "description"
# third-party docstrings (Gymnasium's Env.step, in Google style) are not ours to render
autodoc_inherit_docstrings = False
autodoc_mock_imports: list[str] = []
autosummary_generate = False
napoleon_google_docstring = False
napoleon_numpy_docstring = True

html_theme = "furo"
html_title = "bdi_ppl"
html_static_path: list[str] = []
