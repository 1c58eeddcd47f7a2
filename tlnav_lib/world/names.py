"""The one rule for names: proposition (and so region) names, the spec language's keywords, ``obstacle``.

The world stage (region names) and the logic stage (the LTL parser) both follow it, so every region
name reads back as itself in a spec. Plain Python, no imports beyond ``re``: the command line's
start-up path reads it.

Examples
--------
>>> identifier_problem("g1") is None
True
>>> "obstacle" in RESERVED_NAMES and "F" in RESERVED_NAMES
True
"""

from __future__ import annotations

import re

__all__ = ["OBSTACLE", "KEYWORD_MEANINGS", "KEYWORDS", "IDENTIFIER_RE", "IDENTIFIER_RULE", "RESERVED_NAMES",
           "identifier_problem"]

#: The proposition that holds on the (inflated) walls; no region may take this name.
OBSTACLE = "obstacle"
#: Words the spec language reads as operators or constants -> what they mean (``V`` is ``R``).
KEYWORD_MEANINGS = {
    "X": "X", "F": "F", "G": "G", "U": "U", "R": "R", "V": "R", "W": "W", "M": "M",
    "true": "true", "TRUE": "true", "false": "false", "FALSE": "false",
}
#: Words the spec language reads as operators or constants, so no proposition can take them.
KEYWORDS = frozenset(KEYWORD_MEANINGS)
#: What a proposition name looks like (then it must not be a keyword).
IDENTIFIER_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: The one rule for proposition (and so region) names, in words.
IDENTIFIER_RULE = ("an ASCII letter or '_' followed by ASCII letters, digits or '_', and not one of "
                   "the LTL keywords " + " ".join(sorted(KEYWORDS, key=lambda w: (len(w), w))))
#: Names a region may not take (the obstacle proposition and every LTL keyword).
RESERVED_NAMES = frozenset({OBSTACLE}) | KEYWORDS


def identifier_problem(name: object) -> str | None:
    """Why ``name`` cannot be a proposition name (see ``IDENTIFIER_RULE``), or None if it can.

    Parameters
    ----------
    name : object
        The candidate name.

    Examples
    --------
    >>> identifier_problem("g1") is None
    True
    >>> identifier_problem("TRUE")
    "is the LTL keyword 'TRUE' (the constant true)"
    """
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not name:
        return "is empty"
    if not IDENTIFIER_RE.fullmatch(name):
        if name[0].isdigit():
            return "starts with a digit"
        m = IDENTIFIER_RE.match(name)
        k = len(m.group()) if m else 0
        return (f"contains {name[k]!r} at position {k + 1}, which is not an ASCII letter, "
                "digit or '_'")
    if name in KEYWORDS:
        meaning = KEYWORD_MEANINGS[name]
        what = f"the constant {meaning}" if meaning in ("true", "false") else f"the operator {meaning}"
        return f"is the LTL keyword {name!r} ({what})"
    return None
