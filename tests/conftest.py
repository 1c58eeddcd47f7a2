"""Shared fixtures of the unit tests (the tracked-files rule is in the repository's conftest.py)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def from_spot():
    """Convert a ``spot.formula`` into our :class:`Formula` by walking Spot's syntax tree."""
    spot = pytest.importorskip("spot")
    from tlnav_lib.logic.ltl import FALSE, TRUE, Formula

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


@pytest.fixture
def run_under_ipympl():
    """Run a Python script in a fresh interpreter with ipympl's backend (what a notebook uses) and
    this checkout first on the path; returns its stdout, fails the test on a non-zero exit."""
    repo = Path(__file__).resolve().parent.parent

    def run(script: str, cwd) -> str:
        env = dict(os.environ, PYTHONPATH=str(repo), MPLBACKEND="module://ipympl.backend_nbagg")
        out = subprocess.run([sys.executable, "-c", script], cwd=cwd, env=env, capture_output=True,
                             text=True, timeout=600, check=False)
        assert out.returncode == 0, out.stderr[-3000:]
        return out.stdout

    return run
