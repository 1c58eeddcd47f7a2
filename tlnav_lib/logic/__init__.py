"""The logic stage: spec text in, formulas, automata and robustness out.

It takes spec text (LTL in :mod:`~tlnav_lib.logic.ltl`, STL in :mod:`~tlnav_lib.logic.stl`,
timed specs in :mod:`~tlnav_lib.logic.timed`) and gives formulas, automata (transition-based
Büchi automata, HOA and DOT text, in :mod:`~tlnav_lib.logic.automata`) and robustness. It may
import the world stage (maps, boxes) and the errors only. This file imports none of the
modules, so ``import tlnav_lib.logic`` stays light.
"""

__all__: list[str] = []  # the names live in the modules
