"""The rule that running the tests never modifies a tracked file, for any ``pytest`` invocation.

It lives at the repository root so it also holds for ``pytest notebooks/`` alone. Figures and
tables that tests and notebooks (under nbmake) write go to a temporary folder: ``TLNAV_FIGURES``
is set for the whole session (the notebooks' kernels inherit it), and
:func:`tlnav_lib.io.paths.figures_path` honours it. At the end of the session the tracked files
are compared with how they were at its start; any new change fails the run.
"""

import os
import subprocess
import tempfile
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parent


def _tracked_changes() -> set | None:
    """``git status`` lines of modified tracked files (None outside a git work tree)."""
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=_ROOT,
                             capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return set(out.stdout.splitlines()) if out.returncode == 0 else None


def pytest_configure(config):
    if not os.environ.get("TLNAV_FIGURES"):
        os.environ["TLNAV_FIGURES"] = tempfile.mkdtemp(prefix="tlnav-figures-")
    config._tlnav_tracked_before = _tracked_changes()


def pytest_sessionfinish(session, exitstatus):
    before = getattr(session.config, "_tlnav_tracked_before", None)
    after = _tracked_changes()
    if before is None or after is None:
        return
    new = sorted(after - before)
    if new:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        msg = "the test run modified tracked files (tests must write into a temporary folder): " + ", ".join(new)
        if reporter is not None:
            reporter.write_line(msg, red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


# Notebook 06 runs the whole reproduction (Figures 1-5 and Table 1); tests/apps/test_reproduce.py executes
# it once and checks what it computed and wrote, so nbmake does not run it a second time.
collect_ignore = ["notebooks/06_figures_and_table1.ipynb"]
