"""The playground's frames on the ipympl canvas (issue 10): a new result redraws only what changed.

Run in a subprocess with ipympl's backend (the other widget tests use Agg). Oracle: a full render
of the same figure state (``canvas.draw()``), compared pixel by pixel with the frame the fast path
sent (the kept background plus the result artists).
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow  # a fresh interpreter with ipympl per test


SCRIPT = r'''
import io, numpy as np, matplotlib
matplotlib.use("module://ipympl.backend_nbagg")
from tlnav_lib.apps.widgets import PlaygroundApp

frames = []
class Socket:  # stands in for the browser: records the frames ipympl sends
    def send_binary(self, blob): frames.append(blob)
    def send_json(self, content): pass

app = PlaygroundApp(stage="milp", background=False)
assert app.interactive
app.canvas.manager.web_sockets.append(Socket())
app.canvas.syncing_data_url = False  # the front end has connected
app.plan()
app.canvas.draw()  # what the front end asks for first: a full render (keeps the background)
def buffer():
    return np.asarray(app.canvas.get_renderer().buffer_rgba()).copy()

results = []
for q1 in (2.0, 12.0):
    app.ctl.set_param("q1", q1)
    results.append(app.ctl.plan())
n = app.fast_frames
for res in results + results[:1]:
    app.ctl.last_result = res
    sent = len(frames)
    app.redraw(now=True)
    assert app.fast_frames == n + 1 and len(frames) == sent + 1, "a new result is sent as one fast frame"
    n += 1
    fast = buffer()
    app.canvas.draw()  # the oracle: a full render of the same state
    full = buffer()
    assert fast.shape == full.shape and (fast == full).all(), int((fast != full).any(axis=2).sum())
a, b = results
# the two results differ on the canvas (the fast frame did draw the new trajectory)
app.ctl.last_result = a; app.redraw(now=True); img_a = buffer()
app.ctl.last_result = b; app.redraw(now=True); img_b = buffer()
assert (img_a != img_b).any(axis=2).sum() > 500

# after any frame nothing is left "stale": IPython's post_execute hook (run by ipykernel after every
# widget message) redraws stale pyplot figures, and a leftover stale mark made a loop of frames
from matplotlib._pylab_helpers import Gcf
asked = []
app.canvas.draw_idle = lambda: asked.append(1)
for name, step in (("fast frame", lambda: app.redraw(now=True)), ("full render", app.canvas.draw)):
    step()
    Gcf.draw_all()
    assert not app.figure.stale and asked == [], (name, asked)
del app.canvas.draw_idle

# a stale marker is a fast frame too; an edit of the map layer is not (full render)
app.ctl.set_param("rho_min", 1.3)
k = app.fast_frames
app.redraw(now=True)
assert app.fast_frames == k + 1
app.ctl.paint((30, 27))
app.redraw(now=True)
assert app.fast_frames == k + 1, "a wall edit must re-render the background"

# savefig draws everything, the robustness axes included
buf = io.BytesIO()
app.figure.savefig(buf, format="png", dpi=80)
from PIL import Image
img = np.asarray(Image.open(buf).convert("L"))
x0, y0, x1, y1 = (app.ax_rho.bbox.extents * 80 / app.figure.dpi).astype(int)
h = img.shape[0]
inside = img[h - y1 + 2:h - y0 - 2, x0 + 2:x1 - 2]
assert (inside < 128).sum() > 200, "the robustness curve is in the saved figure"
print("ok", app.fast_frames)
'''


def test_fast_frames_equal_a_full_render(tmp_path, run_under_ipympl):
    assert run_under_ipympl(SCRIPT, tmp_path).startswith("ok")
