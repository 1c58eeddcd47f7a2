"""Where the package's data, the project's figures and the notebooks' outputs are:
:func:`~tlnav_lib.io.paths.data_path`, :func:`~tlnav_lib.io.paths.figures_path`,
:func:`~tlnav_lib.io.paths.notebook_path`.

Examples
--------
>>> data_path("scenarios", "simple.toml").name
'simple.toml'
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from ..errors import ScenarioError

__all__ = ["data_path", "figures_path", "notebook_path"]


def data_path(*parts: str) -> Path:
    """Path inside the data shipped with the package (``tlnav_lib/data``: scenarios, maps, paper figures).

    The data are package data, found with ``importlib.resources``, so they are there after a
    normal (non-editable) install as well as in a checkout (where ``data/`` links to them).
    ``TLNAV_DATA`` names another folder to use instead.
    """
    root = os.environ.get("TLNAV_DATA")
    base = Path(root) if root else _package_data()
    return base.joinpath(*parts)


def _package_data() -> Path:
    data = resources.files("tlnav_lib") / "data"
    if not isinstance(data, Path):  # e.g. imported from a zip file, which pip never installs
        raise ScenarioError(f"the package data of tlnav_lib are not a folder on disk ({data}); "
                            "install tlnav with pip or set TLNAV_DATA")
    return data


def figures_path(*parts: str) -> Path:
    """Path inside the folder for figures and tables, created if needed.

    That folder is ``TLNAV_FIGURES`` when set; else the ``figures/`` folder of the source checkout
    the package is imported from; else (an installed package) ``figures/`` in the current directory.
    """
    root = os.environ.get("TLNAV_FIGURES")
    if root:
        base = Path(root)
    else:
        checkout = Path(__file__).resolve().parents[2]
        in_checkout = (checkout / "pyproject.toml").is_file() and (checkout / "figures").is_dir()
        base = checkout / "figures" if in_checkout else Path.cwd() / "figures"
    base.mkdir(parents=True, exist_ok=True)
    return base.joinpath(*parts)



def notebook_path(*parts: str) -> Path:
    """Path inside the folder the notebooks write their figures and files to, created if needed.

    That folder is ``TLNAV_NOTEBOOK_OUT`` when set; else ``notebooks/`` inside
    :func:`figures_path`'s folder: ``figures/notebooks/`` in a checkout, which is git-ignored, so a
    notebook run by hand never rewrites a committed figure (under pytest ``TLNAV_FIGURES`` is a
    temporary folder, and so is this one). The committed notebook figures (``figures/fig01_maps.png``,
    ``figures/07_playground.png``, ...) are refreshed on purpose by running the notebook with
    ``TLNAV_NOTEBOOK_OUT=figures`` (see the tutorials page of the documentation).

    Examples
    --------
    >>> notebook_path("fig.png").parent.name in ("notebooks", os.environ.get("TLNAV_NOTEBOOK_OUT", ""))
    True
    """
    root = os.environ.get("TLNAV_NOTEBOOK_OUT")
    base = Path(root) if root else figures_path("notebooks")
    base.mkdir(parents=True, exist_ok=True)
    return base.joinpath(*parts)
