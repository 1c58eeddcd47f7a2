"""The tracking stage: from a reference path to a certified trajectory.

Takes a reference (one waypoint per time step, from the planning stage, A* or RRT*), the goal
visits along it, the map, the named regions, the controller settings
(:class:`~tlnav_lib.world.scenario.ControllerSettings`) and :class:`~tlnav_lib.tracking.milp.MilpSettings`;
gives a :class:`~tlnav_lib.tracking.milp.TrackingResult` whose
:class:`~tlnav_lib.vehicle.trajectory.Trajectory` keeps ``rho_min`` from the walls (safe boxes) and the
reference's labels. Entry points: :func:`tlnav_lib.tracking.milp.track`, :class:`~tlnav_lib.tracking.milp.Tracker`,
and the monolithic STL MILP of :mod:`tlnav_lib.tracking.stl_milp`.

May import the lower stages ``world``, ``logic``, ``vehicle`` and ``planning`` (their public names only).
Nothing is imported here: ``import tlnav_lib.tracking`` stays light (no cvxpy, no numpy).
"""
