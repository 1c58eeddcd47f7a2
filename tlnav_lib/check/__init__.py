"""The check stage: the independent check of what was planned and flown.

Takes a trajectory (or a path) and a scenario; gives :mod:`~tlnav_lib.check.spec_check` the spec's
verdict on the flown label word and the distances to the walls, and :mod:`~tlnav_lib.check.metrics`
the path metrics (heading changes, turning). It may import :mod:`tlnav_lib.world`,
:mod:`tlnav_lib.logic` and :mod:`tlnav_lib.vehicle`; it shares no code with the planner's product
search (:mod:`tlnav_lib.planning.product`) or the tracking internals, so a bug there cannot hide
itself here. Nothing is imported here eagerly.
"""
