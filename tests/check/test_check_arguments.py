"""``check_spec`` refuses a word that is not a LabelWord (a string used to raise AttributeError)."""

from __future__ import annotations

import pytest

from tlnav_lib.check.spec_check import check_spec
from tlnav_lib.errors import ConfigError
from tlnav_lib.logic.words import LabelWord


def test_check_spec_refuses_bad_arguments_naming_them():
    word = LabelWord(prefix=(frozenset(), frozenset({"a"})), loop=(frozenset({"a"}),))
    assert check_spec("F a", word).satisfied and not check_spec("G !a", word).satisfied
    for bad in ("a", ["a"], None, ({"a"},)):
        with pytest.raises(ConfigError, match="check_spec's argument word must be a LabelWord"):
            check_spec("F a", bad)
    for spec in (None, 3):
        with pytest.raises(ConfigError, match="check_spec's argument spec"):
            check_spec(spec, word)
