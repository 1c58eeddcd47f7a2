"""File I/O at the edge: reads and writes scenario files and finds the package's data.

It takes scenario TOML files (:mod:`~tlnav_lib.io.scenario_toml`: ``load_scenario``,
``scenario_from_dict``, ``paper_scenario``, ``scenario_to_toml``) and gives the world types of
:mod:`tlnav_lib.world.scenario`, checked once, here; :mod:`~tlnav_lib.io.paths` gives ``data_path``
and ``figures_path``. It may import every lower stage (it uses errors, world and logic); nothing
inside the stages imports it (only the apps and the package facade do). Importing this package
imports neither submodule.
"""
