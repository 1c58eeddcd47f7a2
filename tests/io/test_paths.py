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
        cells = json.loads(nb.read_text(encoding="utf-8"))["cells"]
        code = "\n".join(c["source"] if isinstance(c["source"], str) else "".join(c["source"])
                         for c in cells if c["cell_type"] == "code")
        if "figures_path" in code:
            bad.append(f"{nb.name}: figures_path")
        from_helper = set(re.findall(r"^\s*(\w+) = notebook_path\(", code, re.M))  # e.g. out = notebook_path(...)
        for line in code.splitlines():
            if writes.search(line) and "notebook_path(" not in line:
                args = set(re.findall(r"\b\w+\b", line.split("(", 1)[1]))
                if not args & from_helper:
                    bad.append(f"{nb.name}: {line.strip()}")
    assert bad == []
