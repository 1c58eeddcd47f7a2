"""The world stage: maps, regions and the scenario types.

It gives the occupancy grids and boxes (:mod:`~tlnav_lib.world.maps`: ``GridMap``, ``Box``, the map
loaders, which read their files through :mod:`~tlnav_lib.world.files`: a regular file within
:data:`~tlnav_lib.world.files.MAX_MAP_FILE_BYTES`) and the domain types of a planning problem (:mod:`~tlnav_lib.world.scenario`: ``Region``,
``ControllerSettings``, ``Scenario``, ``OBSTACLE``, ``MAX_REGIONS``, the defaults). It imports only
:mod:`tlnav_lib.errors`; reading scenario files is :mod:`tlnav_lib.io`'s. Importing this package
imports neither submodule.
"""
