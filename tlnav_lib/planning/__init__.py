"""The planning stage: a map's transition system and a spec in, the reference the MILP tracks out.

:mod:`~tlnav_lib.planning.transition_system` builds the grid's transition system;
:mod:`~tlnav_lib.planning.product` searches its product with the spec's automaton for the shortest
run (the compiled engine and its lasso search in :mod:`~tlnav_lib.planning.lasso`);
:mod:`~tlnav_lib.planning.reference` turns the plan into the reference (its re-timing, goal visits,
labels and label word); :mod:`~tlnav_lib.planning.timed_route` picks a timed spec's route and
schedule. :mod:`~tlnav_lib.planning.nusmv` is the NuSMV interchange, and
:mod:`~tlnav_lib.planning.baselines` the A* and RRT* baselines.

It may import :mod:`tlnav_lib.world`, :mod:`tlnav_lib.logic` and :mod:`tlnav_lib.vehicle` (and
:mod:`tlnav_lib.errors`), never tracking, check, pipeline, io or apps.
"""

__all__: list[str] = []  # the stage's names live in its modules (tlnav_lib.planning.product, ...)
