"""Sphinx configuration of the tlnav documentation.

Build (warnings are errors, as in CI)::

    pip install -r docs/requirements.txt
    sphinx-build -W --keep-going -b html docs docs/_build/html

The API reference is generated from the docstrings at build time (autodoc + napoleon); the
notebooks are rendered by myst-nb from their committed, output-free form and never executed.
"""

from __future__ import annotations

import inspect
import os
import shutil
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives
from sphinx.util import logging

import tlnav_lib

project = "tlnav"
author = "The tlnav developers"
copyright = "2024-2025, the tlnav developers (MIT licence)"
version = release = tlnav_lib.__version__  # the one version number, in tlnav_lib/__init__.py

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_nb",
]

# Markdown pages (MyST) and notebooks (myst-nb); .md and .ipynb are registered by myst_nb.
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**.ipynb_checkpoints"]
myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3

# Notebooks: shown as committed (no outputs); running them is the tests' job (nbmake), not the docs'.
nb_execution_mode = "off"
nb_merge_streams = True

# API reference: numpy-style docstrings, members in source order, no imported names twice.
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_preserve_defaults = True
autosummary_generate = False  # the stage pages list their modules by hand (grouped by stage)
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_ivar = False
napoleon_use_rtype = False
napoleon_preprocess_types = False
napoleon_attr_annotations = True
python_use_unqualified_type_names = True

# A broken cross-reference (:func:, :meth:, :mod:, :attr:, :data:, :exc:, :doc:, :ref:) fails the
# build. Type descriptions ("ndarray, shape (N, 2)", "dict of str to Box") are prose, not links,
# so class references in them are not checked.
nitpicky = True
nitpick_ignore_regex = [("py:class", r".*")]

# "more than one target found" for words of type descriptions such as "path" or "name".
suppress_warnings = ["ref.python"]
add_module_names = False

html_theme = "furo"
html_title = f"tlnav {release}"
html_static_path = []
html_show_sourcelink = False

logger = logging.getLogger("tlnav.docs")

# The tutorials are the notebooks of notebooks/, linked into docs/tutorials/ at every build (the
# links are not committed: docs/.gitignore), so a new notebook appears without editing the docs.
DOCS = Path(__file__).resolve().parent
NOTEBOOKS = DOCS.parent / "notebooks"
TUTORIALS = DOCS / "tutorials"


def _link_notebooks() -> None:
    for old in TUTORIALS.glob("*.ipynb"):  # every notebook here is a link or copy made below
        old.unlink()
    for nb in sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        target = TUTORIALS / nb.name
        try:
            target.symlink_to(os.path.relpath(nb, TUTORIALS))
        except OSError:  # no symlinks (some Windows setups): a copy, refreshed at every build
            shutil.copyfile(nb, target)


_link_notebooks()


def _warn_undocumented(app, what, name, obj, skip, options):
    """A public function, class or method of tlnav_lib without a docstring fails the build."""
    short = name.rsplit(".", 1)[-1]
    if skip or short.startswith("_"):
        return None
    if (inspect.isfunction(obj) or inspect.isclass(obj)) and not (inspect.getdoc(obj) or "").strip():
        module = getattr(obj, "__module__", "") or ""
        if module.startswith("tlnav_lib"):
            logger.warning(f"public {'class' if inspect.isclass(obj) else 'function'} "
                           f"{module}.{obj.__qualname__} has no docstring")
    return None


class TlnavHelp(Directive):
    """``.. tlnav-help:: plan`` renders ``tlnav plan --help`` (the live argparse text)."""

    optional_arguments = 1

    def run(self):
        from tlnav_lib.apps.cli import build_parser

        os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal; the page should not
        parser = build_parser()
        if self.arguments:
            sub = next(a for a in parser._actions if a.dest == "command")
            parser = sub.choices[self.arguments[0]]
        text = parser.format_help()
        return [nodes.literal_block(text, text, language="text")]


def setup(app):
    app.connect("autodoc-skip-member", _warn_undocumented)
    directives.register_directive("tlnav-help", TlnavHelp)
    return {"parallel_read_safe": True}
