"""Sphinx configuration of the chaints documentation (MyST Markdown, autodoc, napoleon).

Build (warnings are errors)::

    .venv/bin/sphinx-build -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))  # chaints_tables: the tables generated from the code
sys.path.insert(0, str(DOCS.parent))  # the package itself, installed or not

from chaints import __version__  # noqa: E402

project = "chaints"
author = "the chaints developers"
copyright = "2026, the chaints developers"
release = __version__
version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "chaints_tables",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "figures/*.py"]

# MyST: $...$ is left alone (the model's prose uses plain text maths), heading anchors
# for links such as model.md#parameter-box
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 4

# autodoc and napoleon: numpydoc-style sections, members in source order
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = True  # the Returns type as :rtype:, so autodoc adds no second one
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
# type names in full, so that each resolves to one target; shown without their module
autodoc_typehints_format = "fully-qualified"
python_use_unqualified_type_names = True
autodoc_default_options = {"members": True, "show-inheritance": False}

# every reference to a chaints name must resolve; references to other packages' names
# cannot be checked offline (no intersphinx here) and are left as text; so are private
# names (a validator inside a field's Annotated type), which are not documented
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"(?!chaints\b).*"), (r"py:.*", r"chaints\..*\._\w+")]

html_theme = "alabaster"
html_title = f"chaints {__version__}"
