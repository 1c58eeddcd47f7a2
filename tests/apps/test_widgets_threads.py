"""Widget callbacks from other threads (ipykernel 7 subshells, issue 14) run on the app's thread.

With ipykernel 7 and JupyterLab 4.4+ each widget's comm messages are handled on its own subshell
thread. Here three threads play those comms at once against an app built inside a running asyncio
loop (the kernel's main thread): canvas messages (a paint stroke, the front end's "draw"), slider
moves, Plan clicks. Checked: every callback, render and plan bookkeeping ran on the loop's thread;
the end state is the one the events describe (the painted cells are walls, the last slider value is
planned); and the kept background still matches the map: a fast frame equals a full render pixel
for pixel. Run in a subprocess with ipympl's backend (the other widget tests use Agg).
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow  # a fresh interpreter with ipympl per test


SCRIPT = r'''
import asyncio, threading, time
import numpy as np, matplotlib
matplotlib.use("module://ipympl.backend_nbagg")
from matplotlib.backends.backend_webagg_core import FigureCanvasWebAggCore
from tlnav_lib.apps.widgets import PlaygroundApp

seen = {}  # method -> thread idents it ran on
def record(cls, name):
    real = getattr(cls, name)
    def wrapped(self, *a, **k):
        seen.setdefault(name, set()).add(threading.get_ident())
        return real(self, *a, **k)
    setattr(cls, name, wrapped)
for name in ("on_press", "on_motion", "on_release", "redraw", "request_plan", "_plan_finished", "_param_changed",
             "_on_draw"):
    record(PlaygroundApp, name)
record(FigureCanvasWebAggCore, "draw")

class Socket:
    def send_binary(self, blob): pass
    def send_json(self, content): pass

async def main():
    app = PlaygroundApp(stage="ltl", background=True, debounce_s=0.05, replan_delay_s=0.05)
    assert app.interactive and app._owner.loop is asyncio.get_running_loop()
    app.canvas.manager.web_sockets.append(Socket())
    app.canvas.syncing_data_url = False
    app.auto_replan.value = True
    app.plan()
    app.canvas.draw()
    h = app.canvas.get_renderer().height
    def pixel(x, y):  # metres -> the front end's canvas pixel (y down)
        px, py = app.ax_map.transData.transform((x, y))
        return float(px), float(h - py)
    def mouse(kind, x, y, buttons):
        px, py = pixel(x, y)
        app.canvas._msg_callbacks(app.canvas, {"type": kind, "x": px, "y": py, "button": 0, "buttons": buttons,
                                               "modifiers": [], "guiEvent": None}, [])
    cells = [(5, j) for j in range(3, 13)]
    def canvas_comm():
        mouse("button_press", 5.5, 3.5, 1)
        for i, j in cells[1:]:
            mouse("motion_notify", i + 0.5, j + 0.5, 1)
            app.canvas._msg_callbacks(app.canvas, {"type": "draw"}, [])  # the front end asks for a render
        mouse("button_release", 5.5, 12.5, 0)
    def slider_comm():
        for k in range(12):
            app.sliders["rho_min"].value = 1.0 + 0.05 * (k % 4)
            time.sleep(0.005)
        app.sliders["rho_min"].value = 1.1
    def button_comm():
        for _ in range(5):
            app.plan_button.click()
            time.sleep(0.01)
    main_thread = threading.get_ident()
    workers = [threading.Thread(target=f) for f in (canvas_comm, slider_comm, button_comm)]
    for w in workers:
        w.start()
    while any(w.is_alive() for w in workers):
        await asyncio.sleep(0.01)
    deadline = time.monotonic() + 300
    while app.busy or app.replan_debounce.pending or app.spec_debounce.pending or app._job is not None:
        assert time.monotonic() < deadline
        await asyncio.sleep(0.02)
    await asyncio.sleep(0.3)
    while app.busy:
        await asyncio.sleep(0.02)
    for name, idents in seen.items():
        assert idents == {main_thread}, (name, len(idents))
    assert {"on_press", "on_motion", "on_release", "_param_changed", "draw"} <= set(seen), sorted(seen)
    assert app._owner.posted > 20
    gm = app.ctl.grid_map
    assert all(gm.occupied[i, j] for i, j in cells), "the stroke painted every cell it crossed"
    assert app.ctl.get_param("rho_min") == 1.1
    res = app.ctl.last_result
    assert res is not None and not app.ctl.is_stale and res.scenario.controller.rho_min == 1.1
    assert all(res.scenario.grid_map.occupied[i, j] for i, j in cells)
    # the kept background matches the map: a fast frame equals a full render
    n = app.fast_frames
    app.redraw(now=True)
    assert app.fast_frames == n + 1
    fast = np.asarray(app.canvas.get_renderer().buffer_rgba()).copy()
    app.canvas.draw()
    full = np.asarray(app.canvas.get_renderer().buffer_rgba()).copy()
    assert (fast == full).all(), int((fast != full).any(axis=2).sum())
    # the figure is not pyplot's (not even after the clicks): IPython's post_execute hook, run after
    # each widget message on its thread, never asks for a render of it in the middle of a frame
    from matplotlib._pylab_helpers import Gcf
    assert app.figure not in [m.canvas.figure for m in Gcf.get_all_fig_managers()]
    asked = []
    app.canvas.draw_idle = lambda: asked.append(1)
    app.figure.stale = True
    Gcf.draw_all()
    assert asked == []
    app._executor.shutdown(wait=True)
    print("ok", app._owner.posted, len(seen))

asyncio.run(main())
'''


def test_callbacks_from_comm_threads_run_on_the_apps_thread(tmp_path, run_under_ipympl):
    assert run_under_ipympl(SCRIPT, tmp_path).startswith("ok")
