"""The STL and timed-spec parsers refuse what is not text, names or a period, with ConfigError.

``parse_stl(None)`` and friends used to end in SpecError or a TypeError from inside, and a single
string as the regions was read letter by letter (``"ab"`` as the regions ``a`` and ``b``).
"""

from __future__ import annotations

import pytest

from tlnav_lib.errors import ConfigError
from tlnav_lib.logic.stl import parse_stl
from tlnav_lib.logic.timed import parse_timed_spec


def test_stl_and_timed_parsers_refuse_bad_arguments_naming_them():
    assert parse_stl("F[0,2] a", ["a"]) == parse_stl("F[0,2] a")
    for text in (None, 3, b"F a", ["F a"]):
        with pytest.raises(ConfigError, match="must be text"):
            parse_stl(text)
        with pytest.raises(ConfigError, match="must be text"):
            parse_timed_spec(text, ("a",), 1.0)
    for names in ("ab", 3, None, [1]):
        if names is not None:
            with pytest.raises(ConfigError, match="signals"):
                parse_stl("F[0,2] a", names)
        with pytest.raises(ConfigError, match="regions"):
            parse_timed_spec("F[0,2] a", names, 1.0)
    for dt in ("1", 0.0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(ConfigError, match="sampling period dt"):
            parse_stl("F[0,2] a", dt=dt)
