"""Meta-test: every public module, class, function and method of tlnav_lib has a docstring."""

import importlib
import inspect
import pkgutil

import tlnav_lib


def public_objects():
    for info in pkgutil.iter_modules(tlnav_lib.__path__):
        if info.name == "__main__":  # importing it runs the command line
            continue
        mod = importlib.import_module(f"tlnav_lib.{info.name}")
        yield info.name, mod
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{info.name}.{name}", obj
                if inspect.isclass(obj):
                    for attr, member in vars(obj).items():
                        if not attr.startswith("_") and inspect.isfunction(member):
                            yield f"{info.name}.{name}.{attr}", member


def test_every_public_name_is_documented():
    undocumented = [name for name, obj in public_objects() if not (obj.__doc__ or "").strip()]
    assert undocumented == []


def test_lazy_exports_resolve():
    for name in tlnav_lib._LAZY:
        assert getattr(tlnav_lib, name).__name__ == name


# ---- the release: one version number, citation metadata, the API reference --------------------
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_version_lives_in_one_place():
    version = tlnav_lib.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+((a|b|rc)\d+)?(\.dev\d+)?", version), version
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "tlnav_lib.__version__"}
    out = subprocess.run([sys.executable, "-m", "tlnav_lib", "--version"], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == f"tlnav {version}"


def test_changelog_names_the_current_version():
    release = re.match(r"\d+\.\d+\.\d+", tlnav_lib.__version__).group(0)
    headings = re.findall(r"^## (\d+\.\d+\.\d+)", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8"), re.M)
    assert headings and headings[0] == release, (headings, tlnav_lib.__version__)


def _read_cff(text: str) -> dict:
    try:
        import yaml
    except ImportError:  # a simple check of the top-level keys without PyYAML
        return {m.group(1): m.group(2).strip().strip('"') for m in re.finditer(r"^([a-z-]+):\s*(.*)$", text, re.M)}
    return yaml.safe_load(text)


def test_citation_cff_parses_and_cites_software_and_paper():
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    cff = _read_cff(text)
    assert cff["cff-version"] == "1.2.0"
    assert cff["type"] == "software"
    assert str(cff["version"]) == tlnav_lib.__version__
    assert cff["license"] == "MIT"
    assert "Temporal Logic Guided Safe Navigation for Autonomous Vehicles" in text
    if isinstance(cff.get("references"), list):
        paper = cff["references"][0]
        assert [a["family-names"] for a in paper["authors"]] == ["Parameshwaran", "Wang"]
        assert paper["year"] == 2024


def test_license_is_the_one_pyproject_names():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert project["project"]["license"] == "MIT"  # an SPDX expression
    assert project["project"]["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License")


def test_every_module_is_in_the_api_reference():
    pages = "".join(p.read_text(encoding="utf-8") for p in (ROOT / "docs" / "api").glob("*.rst"))
    documented = set(re.findall(r"^\.\. automodule:: tlnav_lib\.([\w.]+)\s*$", pages, re.M))
    modules = {info.name.removeprefix("tlnav_lib.") for info in pkgutil.walk_packages(tlnav_lib.__path__, "tlnav_lib.")}
    modules -= {"__main__"}
    assert modules - documented == set(), "add these modules to a stage page of docs/api/"
    assert documented - modules == set(), "these docs/api/ entries name no module"


def _sync_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "docs" / "sync_readme_table.py"
    spec = importlib.util.spec_from_file_location("sync_readme_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_readme_table_1_is_the_committed_figures_table1_md():
    """README.md shows figures/table1.md (what `tlnav reproduce` writes) verbatim between its markers."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text(encoding="utf-8")
    begin = [ln for ln in readme.splitlines() if ln.startswith("<!-- table1:begin")]
    assert len(begin) == 1 and readme.count("<!-- table1:end -->") == 1, "the README's Table 1 markers"
    block = readme.split(begin[0] + "\n", 1)[1].split("<!-- table1:end -->", 1)[0]
    table = (root / "figures" / "table1.md").read_text(encoding="utf-8")
    assert block.strip() == table.strip(), "README.md's Table 1 is stale: run python docs/sync_readme_table.py"


def test_the_sync_script_rewrites_only_the_block():
    sync = _sync_script()
    stale = f"intro\n\n{sync.BEGIN}\n| a |\n|---|\n| 1 |\n{sync.END}\n\nafter\n"
    new = sync.synced(stale, "| a |\n|---|\n| 2 |\n")
    assert new == f"intro\n\n{sync.BEGIN}\n| a |\n|---|\n| 2 |\n{sync.END}\n\nafter\n"
    assert sync.synced(new, "| a |\n|---|\n| 2 |") == new
    import pytest

    with pytest.raises(ValueError, match="table1:end"):
        sync.synced("no markers here", "| a |")


def test_the_documentation_speaks_of_the_project_not_of_its_work_items():
    """No "issue 10" and the like in docstrings, pages, notebooks, benchmarks, README or CHANGELOG."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    files = [root / "README.md", root / "CHANGELOG.md"]
    for folder, exts in (("tlnav_lib", (".py", ".md")), ("docs", (".md", ".rst", ".py")), ("notebooks", (".ipynb",)),
                         ("benchmarks", (".py", ".md"))):
        files += [p for p in sorted((root / folder).rglob("*")) if p.suffix in exts and "_build" not in p.parts]
    pattern = re.compile(r"\bissues? #?\d+", re.IGNORECASE)
    hits = [f"{p.relative_to(root)}:{n}: {line.strip()[:80]}" for p in files
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if pattern.search(line)]
    assert hits == []


def test_no_module_summary_is_cut_at_an_abbreviation():
    """autosummary's one-line summary ends at the first ". ": "(Sec. 3.2" would cut it."""
    import re

    cut = []
    for m in pkgutil.walk_packages(tlnav_lib.__path__, "tlnav_lib."):
        if m.name.endswith("__main__"):
            continue
        first = (importlib.import_module(m.name).__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        sentence = re.match(r"(.*?\.)(?:\s|$)", first)
        if sentence and re.search(r"\b(Sec|Secs|Fig|Eq|Eqs|e\.g|i\.e|cf|vs|etc|al|approx|No)\.$", sentence.group(1)):
            cut.append(f"{m.name}: {sentence.group(1)}")
    assert cut == []
