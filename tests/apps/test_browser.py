"""The playground notebook in a real JupyterLab, driven by headless Chromium (marker ``browser``).

A fixture starts JupyterLab on 127.0.0.1 (free port, random token, root = the repository, autosave
off so the committed notebook stays without outputs), the test runs every cell through the Run
menu, moves the ρ_min slider with the keyboard and checks the stale marker (issue 14), types a
broken spec and checks that Plan is disabled and the old result stays, clicks Plan and checks that
the displayed metrics and the plot change (and that the busy spinner showed), then paints a wall
with the mouse and times, in the page, when the stroke reaches the canvas. Screenshots go to
``test-artifacts/``. The harness (:func:`jupyterlab_server`, :func:`open_playground`,
:func:`plot_latency`, :func:`stroke_latency`) is shared with ``benchmarks/bench_playground.py``.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
import uuid
from pathlib import Path

import pytest

from tlnav_lib.apps.playground import PlaygroundController

CHROMIUM = Path("/usr/bin/chromium")
REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = "notebooks/07_playground.ipynb"
ARTIFACTS = REPO / "test-artifacts"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} not found: Debian's chromium is needed"),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def jupyterlab_server(repo: Path = REPO):
    """A JupyterLab server on ``repo``; yields ``(base_url, token)`` and stops it afterwards.

    Free port on 127.0.0.1, random token, autosave off (the committed notebook stays without
    outputs; it is restored if it changed anyway). Also used by ``benchmarks/bench_playground.py``.
    """
    port, token = _free_port(), uuid.uuid4().hex
    nb_path = repo / NOTEBOOK
    original = nb_path.read_bytes()
    with tempfile.TemporaryDirectory(prefix="tlnav-lab-") as tmp:
        settings = Path(tmp) / "settings" / "@jupyterlab" / "docmanager-extension"
        settings.mkdir(parents=True)
        (settings / "plugin.jupyterlab-settings").write_text(json.dumps({"autosave": False}))
        news = Path(tmp) / "settings" / "@jupyterlab" / "apputils-extension"
        news.mkdir(parents=True)
        (news / "notification.jupyterlab-settings").write_text(json.dumps({"fetchNews": "false"}))
        (Path(tmp) / "workspaces").mkdir()
        log = open(Path(tmp) / "jupyter.log", "wb")
        cmd = [sys.executable, "-m", "jupyter", "lab", "--no-browser", "--ServerApp.ip=127.0.0.1",
               f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
               f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={repo}",
               f"--LabApp.user_settings_dir={Path(tmp) / 'settings'}",
               f"--LabApp.workspaces_dir={Path(tmp) / 'workspaces'}",
               "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
               "--LabApp.extension_manager=readonly", "--ServerApp.terminals_enabled=False"]
        if hasattr(os, "geteuid") and os.geteuid() == 0:  # containers often run as root
            cmd.append("--allow-root")
        env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
        # the notebook saves a figure: into a temporary folder, never over the tracked one
        env.setdefault("TLNAV_FIGURES", str(Path(tmp) / "figures"))
        proc = subprocess.Popen(cmd, cwd=repo, stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 90
            while True:
                if proc.poll() is not None:
                    log.flush()
                    raise RuntimeError("JupyterLab exited early:\n" + (Path(tmp) / "jupyter.log").read_text()[-3000:])
                try:
                    with urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2) as r:
                        if r.status == 200:
                            break
                except OSError:
                    pass
                if time.monotonic() > deadline:
                    raise RuntimeError("JupyterLab did not answer within 90 s")
                time.sleep(0.5)
            yield base, token
        finally:
            # SIGTERM lets the server shut its kernels down; then make sure the whole group is gone
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # kernels left in the session, if any
            except ProcessLookupError:
                pass
            log.close()
            if nb_path.read_bytes() != original:  # never leave outputs in the committed notebook
                nb_path.write_bytes(original)


@pytest.fixture(scope="module")
def jupyterlab():
    """:func:`jupyterlab_server` for the module's tests."""
    try:
        with jupyterlab_server() as server:
            yield server
    except RuntimeError as exc:
        pytest.fail(str(exc))


def _wait_kernel_idle(base: str, token: str, timeout: float = 90.0) -> None:
    """Poll the server's REST API until a kernel runs and is idle."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with urllib.request.urlopen(f"{base}/api/kernels?token={token}", timeout=5) as r:
            kernels = json.load(r)
        if kernels and all(k.get("execution_state") == "idle" for k in kernels):
            return
        time.sleep(0.5)
    pytest.fail(f"no idle kernel after {timeout:.0f} s: {kernels}")


def _metrics(page) -> str:
    return page.locator(".tlnav-metrics").inner_text()


def _row(text: str, name: str) -> str:
    """Value next to ``name`` in the metrics table's text (name/value cells separated by tabs)."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.split("\t") if c.strip()]
        for k in range(0, len(cells) - 1, 2):
            if cells[k] == name:
                return cells[k + 1]
    raise AssertionError(f"no {name!r} entry in the metrics:\n{text}")


def _number(text: str) -> float:
    """The first number in ``text`` ("1.27 m ≥ ρ_min 1 m: pass" -> 1.27)."""
    return float(re.search(r"-?\d+(?:\.\d+)?", text).group(0))


def _plan_and_wait(page) -> int:
    """Click Plan, wait until the status line reports the outcome, return the path length shown (m)."""
    before = page.locator(".tlnav-status").inner_text()
    page.click(".tlnav-plan")
    page.wait_for_function(
        "(before) => { const s = document.querySelector('.tlnav-status').innerText;"
        " return s !== before && /done in|not planned|no plan|error|failed/.test(s); }", arg=before,
        timeout=120_000)
    status = page.locator(".tlnav-status").inner_text()
    assert "done in" in status, status
    return round(_number(_row(_metrics(page), "path length")))  # 1 m cells: moves


#: Page instrumentation (times are ``performance.now()`` ms): frames drawn on the playground's
#: canvas, status-line and busy-indicator changes, and input events.
INSTRUMENT_JS = """() => {
  if (window.__tl) return;
  const tl = window.__tl = {frames: [], status: [], busy: [], inputs: [], black: null};
  const draw = CanvasRenderingContext2D.prototype.drawImage;
  CanvasRenderingContext2D.prototype.drawImage = function (...args) {
    const out = draw.apply(this, args);
    const c = this.canvas;
    if (c && c.closest && c.closest('.tlnav-figure') && c.style.zIndex === '0') tl.frames.push(performance.now());
    return out;
  };
  for (const ev of ['keydown', 'mousedown', 'mouseup'])
    document.addEventListener(ev, () => tl.inputs.push([ev, performance.now()]), true);
  const status = document.querySelector('.tlnav-status'), busy = document.querySelector('.tlnav-busy');
  const opts = {childList: true, subtree: true, characterData: true};
  new MutationObserver(() => tl.status.push([performance.now(), status.innerText])).observe(status, opts);
  if (busy) new MutationObserver(() => tl.busy.push([performance.now(), !!busy.querySelector('.tlnav-spinner')]))
    .observe(busy, opts);
}"""


def instrument(page) -> None:
    """Install :data:`INSTRUMENT_JS` (once the playground's widgets are on the page)."""
    page.evaluate(INSTRUMENT_JS)


def plot_latency(page, action, timeout_ms: int = 120_000) -> dict:
    """Run ``action()`` (a click or key press) and time it until the plot shows the new plan.

    Returns ``{"done_s", "plot_s", "status", "spinner", "frames"}``: seconds from the first input
    event to the status line reporting the finished plan, and to the canvas frame with the result
    (the first drawn after that; ipympl's own refreshes may follow); ``spinner``: whether the
    busy spinner was shown; ``frames``: every frame's time (ms) from the input.
    """
    mark = page.evaluate("() => ({f: __tl.frames.length, s: __tl.status.length, i: __tl.inputs.length,"
                         " b: __tl.busy.length})")
    action()
    page.wait_for_function(
        "(m) => __tl.status.slice(m.s).some(x => /done in|error|failed|no plan|not planned/.test(x[1]))",
        arg=mark, timeout=timeout_ms)
    page.wait_for_timeout(1500)
    return page.evaluate("""(m) => {
        const t0 = __tl.inputs[m.i][1];
        const done = __tl.status.slice(m.s).find(x => /done in|error|failed|no plan|not planned/.test(x[1]));
        // the kernel sends the frame right after the status: the first frame the page draws after
        // the status changed (or, if the page drew it first, the last one before)
        const after = __tl.frames.slice(m.f).filter(t => t >= done[0]);
        const before = __tl.frames.slice(m.f).filter(t => t >= t0 && t < done[0]);
        const f = after.length ? after[0] : (before.length ? before[before.length - 1] : null);
        return {done_s: (done[0] - t0) / 1000, status: done[1], plot_s: f === null ? null : (f - t0) / 1000,
                frames: __tl.frames.slice(m.f).map(t => Math.round(t - t0)),
                spinner: __tl.busy.slice(m.b).some(x => x[1])};
    }""", mark)


def stroke_latency(page, start, end, probe, steps: int = 20) -> float:
    """Paint a stroke from ``start`` to ``end`` (metres) with the mouse; seconds from the mouse-up
    to the first animation frame where the canvas is dark at ``probe`` (metres; 0 if it was
    drawn before the button was released). The mouse-up's page time is left in ``__tl.up``."""
    x, y = _canvas_px(probe)
    (x0, y0), (x1, y1) = _canvas_px(start), _canvas_px(end)
    px = page.evaluate("() => { const c = document.querySelector('.tlnav-figure canvas');"
                       " const r = c.getBoundingClientRect(); return [r.left, r.top]; }")
    page.evaluate("""([x, y]) => {
        const c = [...document.querySelectorAll('.tlnav-figure canvas')].find(c => c.style.zIndex === '0');
        const ctx = c.getContext('2d'); __tl.black = null;
        const step = () => {
            const p = ctx.getImageData(Math.round(x), Math.round(y), 1, 1).data;
            if (p[0] < 60 && p[1] < 60 && p[2] < 60) { __tl.black = performance.now(); return; }
            requestAnimationFrame(step);
        };
        step();
    }""", [x, y])
    page.mouse.move(px[0] + x0, px[1] + y0)
    page.mouse.down()
    page.mouse.move(px[0] + x1, px[1] + y1, steps=steps)
    page.mouse.up()
    page.wait_for_function("() => __tl.black !== null", timeout=20_000)
    up = page.evaluate("() => (__tl.up = __tl.inputs.filter(e => e[0] === 'mouseup').pop()[1])")
    return max(0.0, (page.evaluate("() => __tl.black") - up) / 1000)


def open_playground(page, base: str, token: str, sync_api) -> None:
    """Open the playground notebook, run all its cells and wait for its own first plan."""
    page.goto(f"{base}/lab/tree/{NOTEBOOK}?token={token}&reset")
    page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=90_000)
    # JupyterLab may ask which kernel to start: take the proposed one (the venv's python3)
    try:
        page.wait_for_selector(".jp-Dialog .jp-mod-accept", timeout=15_000)
        page.click(".jp-Dialog .jp-mod-accept")
    except sync_api.TimeoutError:
        pass
    _wait_kernel_idle(base, token)
    page.click(".lm-MenuBar-itemLabel:text-is('Run')")
    page.click(".lm-Menu-itemLabel:text-is('Run All Cells')")
    page.wait_for_selector(".tlnav-plan", timeout=90_000)
    # the notebook plans once by itself; wait for that and for the last cell
    page.wait_for_function(
        "() => { const s = document.querySelector('.tlnav-status');"
        " return s && /done in|error/.test(s.innerText); }", timeout=120_000)
    page.wait_for_function(
        "() => [...document.querySelectorAll('.jp-OutputArea-output')]"
        ".some(e => e.innerText.includes('spec OK: F g1 & G !obstacle'))", timeout=60_000)


@functools.lru_cache(maxsize=1)
def _canvas_layout():
    """The playground's figure on the 30 x 20 empty room, laid out with Agg (as the canvas draws it)."""
    import matplotlib

    matplotlib.use("Agg")
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl")
    app.ctl.new_empty_map(30, 20)
    app.redraw()
    app.canvas.draw()
    return app


def _canvas_px(point) -> tuple[float, float]:
    """CSS pixel of a map point (metres) on the playground's canvas, from the same layout drawn with Agg."""
    app = _canvas_layout()
    x, y = app.ax_map.transData.transform(point)
    return float(x), float(app.figure.bbox.height - y)


def test_playground_in_jupyterlab(jupyterlab):
    sync_api = pytest.importorskip("playwright.sync_api")
    from PIL import Image, ImageChops

    base, token = jupyterlab
    ARTIFACTS.mkdir(exist_ok=True)
    # the same edit done through the controller: the oracle for the mouse-painted wall
    stroke_start, stroke_end = (15.5, 0.5), (15.5, 15.5)  # cell centres: column 15, rows 0..15
    room = PlaygroundController()
    room.new_empty_map(30, 20)
    moves_open_expected = room.plan(stage="ltl").reference.num_moves
    room.paint_segment(stroke_start, stroke_end)
    moves_wall_expected = room.plan(stage="ltl").reference.num_moves
    assert moves_wall_expected > moves_open_expected
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1700})
            page.set_default_timeout(60_000)
            open_playground(page, base, token, sync_api)
            instrument(page)
            status = page.locator(".tlnav-status").inner_text()
            assert "done in" in status, status
            figure = page.locator(".tlnav-figure")
            figure.scroll_into_view_if_needed()
            page.wait_for_timeout(1500)  # let the canvas repaint
            before_text = _metrics(page)
            figure.screenshot(path=str(ARTIFACTS / "browser_plot_before.png"))
            page.locator(".tlnav-playground").screenshot(path=str(ARTIFACTS / "browser_before.png"))
            assert "ρ_min 1 m: pass" in _row(before_text, "ρ (safety)")
            assert page.locator(".tlnav-stale").inner_text().strip() == ""

            # ρ_min 1.0 -> 1.5 with the keyboard on the slider handle (step 0.1), auto re-plan off
            handle = page.locator(".tlnav-rho_min .noUi-handle")
            handle.scroll_into_view_if_needed()
            handle.focus()
            for _ in range(5):
                page.keyboard.press("ArrowRight")
            readout = page.locator(".tlnav-rho_min .widget-readout")
            page.wait_for_function(
                "() => document.querySelector('.tlnav-rho_min .widget-readout').innerText.trim() === '1.50'",
                timeout=10_000)
            assert readout.inner_text().strip() == "1.50"
            # the shown result is marked out of date, and still shown (issue 14, defect 1)
            page.wait_for_function(
                "() => document.querySelector('.tlnav-stale').innerText.includes('→ 1.5 m')",
                timeout=20_000)
            stale_text = page.locator(".tlnav-stale").inner_text()
            assert "ρ_min 1 → 1.5 m" in stale_text and "press Plan" in stale_text, stale_text
            assert page.locator(".tlnav-result-stale").count() == 1
            page.wait_for_timeout(800)  # let the dimmed canvas arrive
            page.locator(".tlnav-playground").screenshot(path=str(ARTIFACTS / "browser_stale.png"))

            # a broken spec typed fast: the feedback settles soon after the last key, Plan is
            # disabled with the reason, and the old result stays (defects 2 and 5)
            spec = page.locator(".tlnav-spec textarea")
            spec.click()
            page.keyboard.press("Control+A")
            page.keyboard.type("F (g1 & G !obstacle & F g1 | F g1 &", delay=15)
            t_last_key = time.monotonic()
            page.wait_for_function(
                "() => document.querySelector('.tlnav-spec-feedback').innerText.includes('column 36')",
                timeout=10_000)
            spec_settle_s = time.monotonic() - t_last_key
            page.wait_for_function(
                "() => { const b = document.querySelector('.tlnav-plan');"
                " return b.disabled && (b.getAttribute('title') || '').includes('fix the spec'); }",
                timeout=5_000)
            assert "ρ (safety)" in _metrics(page) and "no plan yet" not in _metrics(page)
            page.locator(".tlnav-playground").screenshot(path=str(ARTIFACTS / "browser_bad_spec.png"))
            page.keyboard.press("Control+A")
            page.keyboard.type("F g1 & G !obstacle", delay=5)
            page.wait_for_function("() => !document.querySelector('.tlnav-plan').disabled", timeout=10_000)
            # Plan runs in the kernel's worker thread: the spinner beside Plan shows meanwhile
            plan_lat = plot_latency(page, lambda: page.click(".tlnav-plan"))
            assert "done in" in plan_lat["status"], plan_lat
            assert plan_lat["spinner"], "no busy indicator while planning"
            assert plan_lat["plot_s"] is not None, "no canvas frame after the plan"
            page.wait_for_function(
                "(before) => { const m = document.querySelector('.tlnav-metrics');"
                " const s = document.querySelector('.tlnav-status');"
                " return m.innerText !== before && /done in|error/.test(s.innerText); }",
                arg=before_text, timeout=120_000)
            status = page.locator(".tlnav-status").inner_text()
            assert "done in" in status, status
            page.wait_for_timeout(1500)
            after_text = _metrics(page)
            figure.screenshot(path=str(ARTIFACTS / "browser_plot_after.png"))
            page.locator(".tlnav-playground").screenshot(path=str(ARTIFACTS / "browser_after.png"))

            assert page.locator(".tlnav-stale").inner_text().strip() == ""

            # paint a wall with the mouse on an empty room and re-plan around it; choosing the
            # map loads it (defect 7)
            page.select_option(".tlnav-map select", label="Empty grid")
            page.wait_for_function(
                "() => document.querySelector('.tlnav-status').innerText.includes('loaded Empty 30 x 20')")
            page.click(".tlnav-stage button:text-is('LTL path')")
            page.wait_for_function(
                "() => document.querySelector('.tlnav-status').innerText.includes('stage: LTL path')")
            moves_open = _plan_and_wait(page)
            page.click(".tlnav-mode button:text-is('paint')")
            stroke_drawn_s = stroke_latency(page, stroke_start, stroke_end, (15.5, 14.5))
            # the stale marker, timed in the page from the same mouse-up (first frame it shows)
            seen = page.wait_for_function(
                "() => document.querySelector('.tlnav-stale').innerText.includes('walls edited')"
                " && performance.now()", polling="raf", timeout=20_000)
            stroke_settle_s = (seen.json_value() - page.evaluate("() => __tl.up")) / 1000
            page.wait_for_timeout(500)
            page.locator(".tlnav-playground").screenshot(path=str(ARTIFACTS / "browser_painted_stale.png"))
            status = page.locator(".tlnav-status").inner_text()
            assert re.fullmatch(r"painted \d+ wall cells", status.strip()), status
            moves_wall = _plan_and_wait(page)
            page.wait_for_timeout(1000)
            page.locator(".tlnav-playground").screenshot(path=str(ARTIFACTS / "browser_painted.png"))
        except Exception:
            page.screenshot(path=str(ARTIFACTS / "browser_failure.png"), full_page=True)
            raise
        finally:
            browser.close()

    assert "ρ_min 1.5 m: pass" in _row(after_text, "ρ (safety)")
    rho_before, rho_after = _number(_row(before_text, "ρ (safety)")), _number(_row(after_text, "ρ (safety)"))
    assert rho_after >= 1.5 - 1e-3 and rho_after != rho_before
    assert _row(after_text, "J") != _row(before_text, "J")
    assert _row(after_text, "spec satisfied").startswith("yes")
    for text in (before_text, after_text):
        assert "np." not in text
    # regression guards with slack for a loaded 2-core CI machine (issue 14 aims at 1 s and 0.5 s;
    # the targets are measured by benchmarks/bench_playground.py --browser; the numbers of this
    # run are in browser_timings.txt; the stroke is timed in the page, per animation frame)
    assert spec_settle_s < 2.0, f"spec feedback settled {spec_settle_s:.2f} s after the last key"
    assert stroke_drawn_s < 2.0, f"the stroke was drawn {stroke_drawn_s:.2f} s after the gesture"
    assert stroke_settle_s < 5.0, f"the stale marker came {stroke_settle_s:.2f} s after the gesture"
    (ARTIFACTS / "browser_timings.txt").write_text(
        f"spec feedback after the last key: {spec_settle_s:.2f} s\n"
        f"stroke drawn on the canvas after mouse up: {stroke_drawn_s:.2f} s\n"
        f"stale marker after mouse up: {stroke_settle_s:.2f} s\n"
        f"Plan click -> status done / plot drawn (Simple, MILP): {plan_lat['done_s']:.2f} / {plan_lat['plot_s']:.2f} s\n")
    assert (moves_open, moves_wall) == (moves_open_expected, moves_wall_expected)
    a = Image.open(ARTIFACTS / "browser_plot_before.png").convert("RGB")
    b = Image.open(ARTIFACTS / "browser_plot_after.png").convert("RGB")
    assert a.size == b.size and a.size[0] > 400 and a.size[1] > 200
    diff = ImageChops.difference(a, b).convert("L").point(lambda v: 255 if v > 40 else 0)
    assert sum(diff.histogram()[255:]) > 200  # the trajectory and the robustness curve moved
