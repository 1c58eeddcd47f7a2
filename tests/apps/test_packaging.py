"""A normal (non-editable) install works with no repository around it.

The sdist and the wheel are built (``python -m build``: the wheel is built from the unpacked sdist,
so a file missing from the sdist is missing from the wheel too) from a copy of the project's
sources, the wheel is installed into a fresh virtual environment outside the repository, and
``tlnav plan`` and ``tlnav reproduce --out DIR`` run there from an empty folder. No network: the
environment reaches the dependencies already installed beside this interpreter through a ``.pth``
file, and the wheel is installed with ``--no-deps --no-index``.
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

import tlnav_lib
from tlnav_lib.apps import reproduce

ROOT = Path(__file__).resolve().parents[2]
SOURCE_DATA = ROOT / "tlnav_lib" / "data"
pytestmark = pytest.mark.slow


def _data_files() -> set[str]:
    """Every file of the package data in the source tree, relative to ``tlnav_lib/data``."""
    return {p.relative_to(SOURCE_DATA).as_posix() for p in SOURCE_DATA.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def _tracked_files() -> list[str]:
    """The repository's tracked files (``git ls-files``), relative to its root."""
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    return [n for n in out.stdout.decode().split("\0") if n]


def _clean_env(**extra) -> dict:
    """This process's environment without anything that points back at the repository."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "TLNAV_DATA", "TLNAV_FIGURES", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(extra)
    return env


def _run(cmd, cwd, env, timeout=600):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{cmd} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def dist(tmp_path_factory):
    """The sdist and the wheel, built from a copy of the sources (the repository stays untouched)."""
    src = tmp_path_factory.mktemp("src")
    for name in _tracked_files():  # what a clean checkout holds, nothing the working tree grew
        if (ROOT / name).is_symlink():  # the top-level data -> tlnav_lib/data convenience link
            continue
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, src / name)
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--outdir", out, src], cwd=src, env=_clean_env())
    (sdist,), (wheel,) = sorted(out.glob("*.tar.gz")), sorted(out.glob("*.whl"))
    return sdist, wheel


@pytest.fixture(scope="module")
def venv(dist, tmp_path_factory):
    """A fresh venv outside the repository with the wheel installed; returns its bin folder."""
    _, wheel = dist
    env_dir = tmp_path_factory.mktemp("venv") / "env"
    _run([sys.executable, "-m", "venv", "--without-pip", env_dir], cwd=env_dir.parent, env=_clean_env())
    bin_dir = env_dir / "bin"
    site = Path(_run([bin_dir / "python", "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=env_dir, env=_clean_env()).stdout.strip())
    # the dependencies (numpy, cvxpy, ...) already installed beside this interpreter, appended
    # after the venv's own site-packages, so the venv's tlnav_lib is the one imported
    (site / "shared_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run([sys.executable, "-m", "pip", "--python", bin_dir / "python", "install", "--no-deps", "--no-index",
          "--quiet", wheel], cwd=env_dir, env=_clean_env())
    return bin_dir, site


def test_the_version_is_the_packages_one(dist):
    sdist, wheel = dist
    v = tlnav_lib.__version__
    assert sdist.name == f"tlnav-{v}.tar.gz"
    assert wheel.name == f"tlnav-{v}-py3-none-any.whl"


def test_wheel_and_sdist_carry_all_the_data(dist):
    sdist, wheel = dist
    expected = _data_files()
    assert {"scenarios/simple.toml", "scenarios/complex.toml", "maps/simpleMap.jpg",
            "maps/complexMap.jpg", "paper_table1.csv"} <= expected
    with zipfile.ZipFile(wheel) as z:
        in_wheel = {n.removeprefix("tlnav_lib/data/") for n in z.namelist() if n.startswith("tlnav_lib/data/")}
    assert in_wheel == expected
    with tarfile.open(sdist) as t:
        prefix = sdist.name.removesuffix(".tar.gz") + "/tlnav_lib/data/"
        in_sdist = {n.removeprefix(prefix) for n in t.getnames() if n.startswith(prefix) and t.getmember(n).isfile()}
    assert in_sdist == expected


def test_sdist_is_the_source_tree_the_tests_need(dist, tmp_path, venv):
    """Every tracked file of the test suite, the notebooks, the docs and the benchmarks is in the
    sdist, and a test file that imports the shared oracles runs from the unpacked sdist."""
    sdist, _ = dist
    prefix = sdist.name.removesuffix(".tar.gz") + "/"
    with tarfile.open(sdist) as t:
        names = {n.removeprefix(prefix) for n in t.getnames() if t.getmember(n).isfile()}
        t.extractall(tmp_path, filter="data")
    wanted = {n for n in _tracked_files()
              if n.split("/")[0] in ("tests", "notebooks", "docs", "benchmarks", "figures")}
    wanted |= {"conftest.py", "environment.txt", "pyproject.toml", "README.md", "LICENSE"}
    assert wanted - names == set()
    assert not {n for n in names if "__pycache__" in n or n.endswith(".pyc")}
    # from the unpacked sdist, with the venv's python: the whole suite is collected (every test
    # module imports, with tests/oracles.py and both conftest.py files) and the map tests run
    bin_dir, _ = venv
    tree = tmp_path / prefix.rstrip("/")
    for args in (["--collect-only", "tests"], ["tests/world/test_maps.py"]):
        r = subprocess.run([bin_dir / "python", "-m", "pytest", "-q", "-p", "no:cacheprovider", *args], cwd=tree,
                           env=_clean_env(), capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        assert "error" not in r.stdout.splitlines()[-1], r.stdout[-3000:]


def test_installed_package_finds_its_data_outside_the_repository(venv, tmp_path):
    bin_dir, site = venv
    code = ("import tlnav_lib; from tlnav_lib import data_path, paper_scenario; "
            "print(tlnav_lib.__file__); print(data_path('scenarios', 'simple.toml')); "
            "print(paper_scenario('complex').grid_map.shape)")
    lines = _run([bin_dir / "python", "-c", code], cwd=tmp_path, env=_clean_env()).stdout.splitlines()
    assert Path(lines[0]).is_relative_to(site), lines[0]
    assert Path(lines[1]).is_relative_to(site) and Path(lines[1]).is_file()
    assert lines[2] == "(104, 82)"


def test_installed_cli_plans_a_paper_scenario(venv, tmp_path):
    bin_dir, site = venv
    scenario = site / "tlnav_lib" / "data" / "scenarios" / "simple.toml"  # the packaged copy
    out = tmp_path / "plan.json"
    _run([bin_dir / "tlnav", "plan", scenario, "--out", out], cwd=tmp_path, env=_clean_env())
    doc = json.loads(out.read_text())
    # the flown motion starts at the scenario's start (7, 5), ends in g1 = [44, 48] x [6, 10] and
    # keeps rho_min: checked on the numbers the installed package wrote (docs/json_format.md)
    x, y = doc["trajectory"]["x"], doc["trajectory"]["y"]
    assert abs(x[0] - 7.0) < 1e-6 and abs(y[0] - 5.0) < 1e-6
    assert 44.0 <= x[-1] <= 48.0 and 6.0 <= y[-1] <= 10.0
    assert doc["spec_satisfied"] is True and doc["rho"]["margin"] >= -1e-6


def test_installed_cli_reproduces_into_a_folder(venv, tmp_path):
    bin_dir, _ = venv
    out = tmp_path / "repro"
    _run([bin_dir / "tlnav", "reproduce", "--out", out], cwd=tmp_path, env=_clean_env(), timeout=900)
    written = {p.name for p in out.iterdir()}
    assert {p.name for p in reproduce.expected_files(out)} <= written
    assert set(os.listdir(tmp_path)) == {"repro"}  # nothing written beside it
