"""One rule for names: a region name reads back as itself in an LTL, a timed and an STL spec.

A region named ``alw`` (or ``ev``, ``inf``, ``not``, ``and``, ``or``, ``until``, ``always``,
``eventually``, ``implies``) used to be accepted at load and then rejected inside a timed spec
with "expected a signal, a number or '('". The STL keywords are now reserved like the LTL ones:
the loader refuses them, naming the word and why.
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib import GridMap, scenario_from_dict
from tlnav_lib.errors import ConfigError, ScenarioError, SpecError
from tlnav_lib.logic.ltl import parse_ltl
from tlnav_lib.logic.stl import parse_stl
from tlnav_lib.logic.timed import parse_timed_spec
from tlnav_lib.world.names import KEYWORDS, RESERVED_NAMES, STL_KEYWORD_MEANINGS, identifier_problem

STL_WORDS = ["alw", "ev", "inf", "not", "and", "or", "until", "always", "eventually", "implies"]


def load(name, spec):
    doc = {"map": {"inflate": 0.0}, "start": {"position": [0.5, 0.5]},
           "regions": {"g1": [3.0, 4.0, 2.0, 3.0], name: [0.0, 1.0, 3.0, 4.0]}, "spec": {"ltl": spec}}
    return scenario_from_dict(doc, grid_map=GridMap(np.zeros((5, 4), bool), 1.0))


def reads_back(name) -> bool:
    """Whether ``name`` is a proposition of its own in all three spec languages (the parsers' view)."""
    try:
        ok_ltl = parse_ltl(f"F {name}").atoms() == {name}
    except (SpecError, ConfigError):
        ok_ltl = False
    try:
        ok_stl = parse_stl(f"F[0,3] {name}", {name}).signals() == {name}
        ok_timed = parse_timed_spec(f"F[0,3] {name} & F g1", (name, "g1"), 1.0).regions == tuple(sorted({name, "g1"}))
    except (SpecError, ConfigError):
        ok_stl = ok_timed = False
    return ok_ltl and ok_stl and ok_timed


def test_stl_keywords_are_refused_as_region_names_and_every_accepted_name_reads_back_everywhere():
    assert set(STL_WORDS) == set(STL_KEYWORD_MEANINGS) and set(STL_WORDS) <= RESERVED_NAMES
    for word in STL_WORDS:
        with pytest.raises(ScenarioError, match=rf"regions\.{word}'.*STL keyword '{word}' \((the operator|the unbounded)"):
            load(word, f"F[0,8] {word} & F g1")
        with pytest.raises(ScenarioError, match=rf"STL keyword '{word}'"):
            load(word, "F g1")  # refused whatever the spec: the rule is about names
    # the rule and the parsers agree on every candidate (keywords of both languages, near misses)
    candidates = sorted(KEYWORDS | set(STL_WORDS)) + ["g1", "Alw", "alw1", "evt", "infx", "AND", "Or", "nota", "_"]
    for name in candidates:
        assert (identifier_problem(name) is None) == reads_back(name), name
        if identifier_problem(name) is None:
            assert load(name, f"F[0,8] {name} & F g1").regions[name].name == name
