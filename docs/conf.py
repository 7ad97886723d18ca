"""Sphinx configuration of the uavfire documentation (``make docs``)."""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # document this checkout's package, whichever one is installed
os.environ.setdefault("MUJOCO_GL", "egl")
# autosummary's recursive walk imports every module; ``uavfire.cli.__main__`` would run the
# console script on import (it is ``python -m uavfire.cli``), so the walk finds a stand-in.
sys.modules.setdefault("uavfire.cli.__main__", types.ModuleType("uavfire.cli.__main__"))

project = "uavfire"
author = "uavfire developers"
copyright = "2026, uavfire developers"
release = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "api/generated/*.md"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autosummary_generate = True
# Members where they are defined: a name a package re-exports (``uavfire.FireTeamEnv``) is
# documented once, under its module (``uavfire.env.FireTeamEnv``).
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_inherit_docstrings = False  # a base class's docstring (Gymnasium's, SB3's) is not ours
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_numpy_docstring = True
napoleon_google_docstring = True  # a few docstrings use "Args:"

html_theme = "furo"
html_title = "uavfire"
