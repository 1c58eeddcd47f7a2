"""Shared fixtures, and the rule that running the tests never modifies a tracked file.

Figures and tables that tests and notebooks (under nbmake) write go to a temporary folder:
``TLNAV_FIGURES`` is set for the whole session (the notebooks' kernels inherit it), and
:func:`tlnav_lib.scenario.figures_path` honours it. At the end of the session the tracked files
are compared with how they were at its start; any new change fails the run.
"""

import os
import subprocess
import tempfile
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parent.parent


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


@pytest.fixture(scope="session")
def from_spot():
    """Convert a ``spot.formula`` into our :class:`Formula` by walking Spot's syntax tree."""
    spot = pytest.importorskip("spot")
    from tlnav_lib.ltl import FALSE, TRUE, Formula

    binary = {spot.op_Implies: "->", spot.op_Equiv: "<->", spot.op_U: "U", spot.op_R: "R",
              spot.op_W: "W", spot.op_M: "M"}
    unary = {spot.op_Not: "!", spot.op_X: "X", spot.op_F: "F", spot.op_G: "G"}
    nary = {spot.op_And: "&", spot.op_Or: "|"}

    def convert(f):
        k = f.kind()
        if k == spot.op_tt:
            return TRUE
        if k == spot.op_ff:
            return FALSE
        if k == spot.op_ap:
            return Formula("ap", (), f.ap_name())
        ch = [convert(c) for c in f]
        if k in unary:
            return Formula(unary[k], (ch[0],))
        if k in binary:
            return Formula(binary[k], (ch[0], ch[1]))
        if k == spot.op_Xor:
            return Formula("!", (Formula("<->", (ch[0], ch[1])),))
        if k in nary:
            out = ch[0]
            for c in ch[1:]:
                out = Formula(nary[k], (out, c))
            return out
        raise ValueError(f"unsupported Spot operator in {f}")

    return convert
