"""Sphinx configuration of genfuzzy's documentation.

Build (warnings are errors, as in CI)::

    python -m sphinx -W -b html docs docs/_build/html

The gallery (``examples/plot_*.py``) runs during the build; ``docs/_ext/genfuzzy_docs.py`` writes
the scenario-key reference and the results pages into ``docs/_generated/`` first.
"""

import os
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # the build has no display; set here, in the build, never in the library

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

import genfuzzy  # noqa: E402

project = "genfuzzy"
author = "the genfuzzy developers"
copyright = "the genfuzzy developers"
version = release = genfuzzy.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
    "genfuzzy_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "_generated",  # included by the pages that show them
    "results",  # data; the pages show its figures and tables
    "auto_examples/*.ipynb",
    "auto_examples/*.py",
    "auto_examples/*.zip",
    "auto_examples/*.json",
    "auto_examples/*.md5",
    "sg_execution_times.rst",
    "build.sh",
]
suppress_warnings = ["myst.header"]

myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autosummary_generate = True
autodoc_default_options = {"members": False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"(^|[\\/])gym_episode\.py$",  # a command-line script, run from the shell
    "within_subsection_order": "genfuzzy_docs.GalleryOrder",
    "download_all_examples": False,
    "remove_config_comments": True,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "show_memory": False,
    "write_computation_times": True,
}
if os.environ.get("GENFUZZY_DOCS_NO_GALLERY"):  # a quick look at the pages: python -m sphinx ...
    sphinx_gallery_conf["plot_gallery"] = "False"

html_theme = "pydata_sphinx_theme"
html_title = "genfuzzy"
html_static_path = ["_static"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 5,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"**": ["sidebar-nav-bs"], "index": []}


# Docstrings are plain-text first (read with help() as much as rendered): an absolute value |x|
# is not a reStructuredText substitution, and a period inside a ``literal`` of the summary line
# does not end the sentence autosummary takes as the summary.
_BARS = re.compile(r"(?<![\\|`])\|(?=\S)([^|\n]*?\S)\|(?![|_])")
_LITERAL = re.compile(r"``.*?``")


def _plain_text_docstring(app, what, name, obj, options, lines):
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not (stripped.startswith(("+-", "+=")) or (stripped.startswith("|") and stripped.endswith("|"))):
            line = _BARS.sub(r"\\|\1\\|", line)  # a table's rows are left alone
        if i == 0:
            line = _LITERAL.sub(lambda m: m.group(0).replace(". ", ".\u200b\u00a0"), line)
        lines[i] = line


def setup(app):
    app.connect("autodoc-process-docstring", _plain_text_docstring, priority=400)
