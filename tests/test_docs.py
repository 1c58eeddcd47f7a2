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
