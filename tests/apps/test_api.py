"""Meta-tests of the public API (issue 13), as python-control's ``docstrings_test.py`` does it.

Every module has ``__all__`` naming only what it defines or re-exports on purpose; the package's
lazy names are the ones ``__all__`` and ``dir()`` show; every parameter of every public function
and method is documented in its numpydoc ``Parameters`` section.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys

import pytest

import tlnav_lib

MODULES = sorted(info.name.removeprefix("tlnav_lib.") for info in pkgutil.walk_packages(tlnav_lib.__path__, "tlnav_lib.")
                 if not info.ispkg and info.name != "tlnav_lib.__main__")
#: numpydoc sections that list parameters.
PARAMETER_SECTIONS = {"Parameters", "Other Parameters", "Keyword Arguments"}

#: Parameters not documented yet, ``{"module.function": (names, ...)}``. Empty since issue 13 documented
#: every one: a new public parameter gets its numpydoc entry, not a line here. An entry that becomes
#: documented must be removed, so the list never goes stale.
KNOWN_UNDOCUMENTED_PARAMETERS: dict[str, tuple[str, ...]] = {}


def _is_header(lines: list[str], i: int) -> bool:
    under = lines[i + 1].strip() if i + 1 < len(lines) else ""
    return bool(lines[i].strip()) and len(under) >= 3 and set(under) == {"-"}


def documented_parameters(doc: str | None) -> set[str]:
    """Names listed in the parameter sections of a numpydoc docstring (``a, b : type`` lists both)."""
    lines = inspect.cleandoc(doc or "").splitlines()
    names: set[str] = set()
    inside = False
    for i, line in enumerate(lines):
        if _is_header(lines, i):
            inside = line.strip() in PARAMETER_SECTIONS
        elif inside and line and not line[0].isspace() and set(line.strip()) != {"-"}:
            head = line.split(" : ")[0] if " : " in line else line.rstrip(":")
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def public_callables():
    """``(module.name[.method], function)`` for the functions and methods each module exports."""
    for modname in MODULES:
        mod = importlib.import_module(f"tlnav_lib.{modname}")
        for name in mod.__all__:
            obj = getattr(mod, name)
            if getattr(obj, "__module__", None) != mod.__name__:
                continue  # a re-export, checked where it is defined
            if inspect.isfunction(obj):
                yield f"{modname}.{name}", obj
            elif inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if not attr.startswith("_") and inspect.isfunction(member):
                        yield f"{modname}.{name}.{attr}", member


def undocumented_parameters(fn) -> tuple[str, ...]:
    params = [p.name for p in inspect.signature(fn).parameters.values()
              if p.name not in ("self", "cls") and not p.name.startswith("_")
              and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    doc = documented_parameters(fn.__doc__)
    return tuple(p for p in params if p not in doc)


def test_the_docstring_parser_reads_numpydoc_parameter_lists():
    doc = """Summary.

    Parameters
    ----------
    a, b : int
        Two.
    c : str, optional
    *args : object

    Returns
    -------
    d : float
    """
    assert documented_parameters(doc) == {"a", "b", "c", "args"}
    assert documented_parameters("No sections.") == set()


def test_every_parameter_of_a_public_function_is_documented():
    missing = {}
    for qual, fn in public_callables():
        gap = undocumented_parameters(fn)
        if gap and KNOWN_UNDOCUMENTED_PARAMETERS.get(qual) != gap:
            missing[qual] = gap
    assert missing == {}, "document these parameters (numpydoc 'Parameters' section)"


def test_the_known_exceptions_are_still_undocumented():
    # the list only shrinks: an entry whose parameters are documented now must go
    found = dict(public_callables())
    stale = [q for q, gap in KNOWN_UNDOCUMENTED_PARAMETERS.items()
             if q not in found or undocumented_parameters(found[q]) != gap]
    assert stale == []


@pytest.mark.parametrize("modname", MODULES)
def test_every_module_has_all_naming_its_public_names(modname):
    mod = importlib.import_module(f"tlnav_lib.{modname}")
    assert isinstance(mod.__all__, (list, tuple)) and len(set(mod.__all__)) == len(mod.__all__)
    assert [n for n in mod.__all__ if not hasattr(mod, n)] == []
    own = {n for n, obj in vars(mod).items() if not n.startswith("_")
           and (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == mod.__name__}
    assert own - set(mod.__all__) == set(), "public functions/classes missing from __all__"


def test_package_all_dir_and_lazy_names_agree():
    from tlnav_lib import errors

    assert set(tlnav_lib.__all__) == set(errors.__all__) | set(tlnav_lib._LAZY)
    assert len(set(tlnav_lib.__all__)) == len(tlnav_lib.__all__)
    assert set(tlnav_lib.__all__) <= set(dir(tlnav_lib))
    for name in tlnav_lib.__all__:
        assert getattr(tlnav_lib, name).__name__ == name


def test_importing_the_package_loads_no_heavy_dependency():
    # issue 13: `tlnav --version` and `tlnav hoa` should not pay for scipy, networkx, cvxpy, pandas
    code = ("import sys, tlnav_lib, tlnav_lib.logic.ltl, tlnav_lib.logic.automata; "
            "print(' '.join(m for m in ('numpy', 'scipy', 'networkx', 'cvxpy', 'pandas', 'matplotlib') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == []


def test_the_command_line_starts_without_the_planners_dependencies():
    # `tlnav --version`, `tlnav hoa` and argument errors need no scipy, networkx, cvxpy, pandas or matplotlib
    code = ("import sys, tlnav_lib.apps.cli; "
            "print(' '.join(m for m in ('scipy', 'networkx', 'cvxpy', 'pandas', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == []
