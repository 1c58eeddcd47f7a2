"""Where notebooks write (tlnav_lib.io.paths.notebook_path): a git-ignored folder, never the committed figures/."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from tlnav_lib.io.paths import figures_path, notebook_path

ROOT = Path(__file__).resolve().parents[2]


def test_notebook_path_is_a_folder_inside_the_figures_folder_unless_told(monkeypatch, tmp_path):
    monkeypatch.setenv("TLNAV_FIGURES", str(tmp_path / "figs"))
    monkeypatch.delenv("TLNAV_NOTEBOOK_OUT", raising=False)
    p = notebook_path("a.png")
    assert p == tmp_path / "figs" / "notebooks" / "a.png" and p.parent.is_dir()
    assert figures_path("a.png") != p
    monkeypatch.setenv("TLNAV_NOTEBOOK_OUT", str(tmp_path / "refresh"))
    assert notebook_path("a.png") == tmp_path / "refresh" / "a.png"


def test_in_a_checkout_the_notebook_folder_is_git_ignored(monkeypatch):
    monkeypatch.delenv("TLNAV_NOTEBOOK_OUT", raising=False)
    monkeypatch.delenv("TLNAV_FIGURES", raising=False)
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    folder = notebook_path()
    assert folder == ROOT / "figures" / "notebooks"
    probe = folder / "07_playground.png"  # also the name of a committed figure in figures/
    out = subprocess.run(["git", "check-ignore", "-q", str(probe)], cwd=ROOT)
    assert out.returncode == 0, f"{probe} is not git-ignored"


def test_no_notebook_writes_into_the_committed_figures_folder():
    """Every file a notebook writes goes through notebook_path (figures_path is the committed figures/)."""
    writes = re.compile(r"savefig\(|to_csv\(|write_text\(|write_task_files\(|plot_bench\(|plot_sweep\(|run_all\(|"
                        r"open\([^)]*['\"]w")
    bad = []
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        for cell in json.loads(nb.read_text(encoding="utf-8"))["cells"]:
            if cell["cell_type"] != "code":
                continue
            src = cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])
            if "figures_path" in src:
                bad.append(f"{nb.name}: figures_path")
            if writes.search(src) and "notebook_path(" not in src:  # a write to a folder not from notebook_path
                bad += [f"{nb.name}: {ln.strip()}" for ln in src.splitlines() if writes.search(ln)]
    assert bad == []
