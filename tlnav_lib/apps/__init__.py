"""The apps stage: the front ends that drive the pipeline for people and for batches.

* :mod:`~tlnav_lib.apps.cli` -- the ``tlnav`` command line (``plan``, ``smv``, ``hoa``, ``reproduce``,
  ``bench``, ``sweep``);
* :mod:`~tlnav_lib.apps.playground` (controller; ``playground_state``, ``playground_jobs``,
  ``playground_text``) and :mod:`~tlnav_lib.apps.widgets` (the ipywidgets app; ``widgets_figure``,
  ``widgets_html``) -- the JupyterLab playground;
* :mod:`~tlnav_lib.apps.bench` (``bench_tasks``, ``bench_jobs``, ``bench_plots``), :mod:`~tlnav_lib.apps.sweep`
  and :mod:`~tlnav_lib.apps.runner` -- benchmarks and parameter sweeps on a resumable Dask runner;
* :mod:`~tlnav_lib.apps.reproduce`, :mod:`~tlnav_lib.apps.evaluate` (Table 1's planner comparison)
  and :mod:`~tlnav_lib.apps.plotting` -- the paper's figures and table.

Takes scenarios, specs and settings from people or files; gives plans, figures, tables and CSV
rows. It may import every stage, :mod:`tlnav_lib.pipeline` and :mod:`tlnav_lib.io`; nothing imports
apps. Nothing is imported here: each front end loads its own (heavy) dependencies.
"""
