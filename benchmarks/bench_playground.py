"""Playground latency: a re-plan after a slider move, and what the user sees in the browser.

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_playground.py [--repeat 5] [--browser]

Part 1 (always): :meth:`PlaygroundController.plan` after a change of q1, q2 or ρ_min on the paper's
Simple and Complex maps (MILP stage, the notebook's settings), median over ``--repeat`` changes,
beside the same re-plans without the cached reference path (the LTL search re-run, as before the
cache), with where the time goes (medians of the pipeline's and the MILP's own timings).

Part 1b (always): the live preview the playground's background plans show first
(:meth:`PlaygroundController.run_plan` with ``preview=True``: the last solution's boxes
re-optimised as an LP, spec-checked) and the refined result after it (the full MILP): the
latency of each from the slider move, the preview's certified gap to the LP bound, and how far
its J was from the refined J in fact. The controller plans with ``MilpSettings(warm_start=True)``:
a re-plan's MILP starts from the previous solution (the preview's); with HiGHS's MILP
(``branch_and_bound=False``) it also skips the LP relaxation, which our branch and bound solves as its root.

Part 1c (``--supersede``): a plan superseded while its MILP runs (the playground's worker thread,
a setting change 0.2 s into the first MILP solve), on Complex and Berlin (three goals, windows):
seconds from the superseding request to the new plan starting in the worker and to its result,
with ``interrupt=False`` (the running plan finishes first, as before) and ``interrupt=True``
(its HiGHS solve is stopped: :mod:`tlnav_lib.tracking.highs`).

Part 2 (``--browser``): JupyterLab + headless Chromium on notebook 07 (the harness of
``tests/apps/test_browser.py``), timed in the page: Plan click -> new plot on Complex, slider key press
(automatic re-plan on) -> new plot on Complex, and paint stroke (mouse-up) -> stroke on the canvas.

Part 2b (``--breakdown``): the same notebook in the browser, with the kernel's side timed too
(probes wrapped around the app's methods from a second kernel client, benchmark-only): where the
time from a key press or a Plan click to the final plot goes: debounce, plan compute (preview and
full MILP) in the worker, waiting for the kernel's loop, rendering, PNG encoding and sending, and
the rest (websocket both ways, the front end's decoding and drawing).

The machine's cores are shared: the load average is printed with the numbers.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import time
from pathlib import Path

from tlnav_lib.apps.playground import PlaygroundController
from tlnav_lib.io.scenario_toml import load_scenario, paper_scenario
from tlnav_lib.pipeline import run

REPO = Path(__file__).resolve().parent.parent
#: Slider values visited (each a change from the one before); the default is restored after each parameter.
CHANGES = {"q1": (6.0, 8.0, 5.0, 9.0, 7.5, 6.5, 8.5), "q2": (0.3, 0.5, 0.35, 0.45, 0.6, 0.25, 0.55),
           "rho_min": (1.1, 0.9, 1.2, 0.8, 1.05, 0.95, 1.15)}
TARGET_MS = {"simple": 150, "complex": 250}
#: Parts of a re-plan, from the results' own timings (seconds).
PARTS = (("LTL", lambda r: r.metrics["LTL time [s]"]),
         ("boxes", lambda r: r.tracking.timings.boxes_s),
         ("LP relax", lambda r: r.tracking.timings.lp_relaxation_s),
         ("compile", lambda r: r.tracking.timings.compile_s),
         ("HiGHS", lambda r: r.tracking.timings.solve_s),
         ("unicycle", lambda r: r.tracking.timings.simulate_s),
         ("MILP total", lambda r: r.tracking.timings.milp_s),
         ("spec check", lambda r: r.metrics.get("spec check time [s]", 0.0)))


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f}"


def ms(seconds: float) -> str:
    return f"{1000 * seconds:6.0f}"


def replan_table(repeat: int) -> None:
    print(f"== re-plan after a slider move (PlaygroundController.plan, MILP stage), median of {repeat} ==")
    print(f"   {load()}")
    head = f"{'map':8} {'change':8} {'median ms':>9} {'no-cache':>9} {'ratio':>6} {'target':>6} |"
    head += "".join(f" {name:>10}" for name, _ in PARTS) + "   (median ms)"
    print(head)
    for name in ("simple", "complex"):
        c = PlaygroundController(paper_scenario(name), stage="milp")
        c.plan()  # warm: imports, transition system, reference path, distance caches
        default = c.controller
        for param, values in CHANGES.items():
            times, old, results = [], [], []
            for v in values[:repeat]:
                c.set_param(param, v)
                t0 = time.perf_counter()
                r = c.plan()
                times.append(time.perf_counter() - t0)
                results.append(r)
                # the same re-plan without the cached reference (transition system still cached)
                scen, ts = c.scenario(), c.transition_system()
                t0 = time.perf_counter()
                run(scen, ts=ts)
                old.append(time.perf_counter() - t0)
            c.controller = default
            med, med_old = statistics.median(times), statistics.median(old)
            parts = "".join(f" {ms(statistics.median(f(r) for r in results)):>10}" for _, f in PARTS)
            ok = "ok" if 1000 * med <= TARGET_MS[name] else "MISS"
            print(f"{name:8} {param:8} {ms(med):>9} {ms(med_old):>9} {med_old / med:6.2f} "
                  f"{TARGET_MS[name]:>4}{ok:>2} |{parts}")
    print(f"   {load()}")


def preview_table(repeat: int) -> None:
    print(f"== live preview, then the full MILP (the playground's background plan), median of {repeat} ==")
    print(f"   {load()}")
    print(f"{'map':8} {'change':8} {'preview ms':>10} {'target':>7} {'final ms':>9} {'plan() ms':>9} |"
          f" {'gap cert %':>10} {'J prev/final-1 %: median':>25} {'max':>6} {'min':>6}  previews")
    for name in ("simple", "complex"):
        c = PlaygroundController(paper_scenario(name), stage="milp")
        c.plan()
        default = c.controller
        for param, values in CHANGES.items():
            t_pre, t_fin, t_plan, gaps, rel, shown = [], [], [], [], [], 0
            for v in values[:repeat]:
                c.set_param(param, v)
                job = c.start_plan()
                t0 = time.perf_counter()
                pre = c.run_plan(job, preview=True)
                t1 = time.perf_counter()
                fin = c.run_plan(job)
                t2 = time.perf_counter()
                c.finish_plan(job, fin)
                if pre is not None and pre.result is not None:
                    shown += 1
                    t_pre.append(t1 - t0)
                    gaps.append(100 * pre.result.tracking.lp_gap)
                    rel.append(100 * (pre.result.tracking.J / fin.result.tracking.J - 1))
                t_fin.append(t2 - t0)
                # the same re-plan the old way (full MILP only, as PlaygroundController.plan does)
                t0 = time.perf_counter()
                c.plan()
                t_plan.append(time.perf_counter() - t0)
            c.controller = default
            c.plan()  # the default's solution again, for the next parameter's previews
            med = statistics.median(t_pre) if t_pre else float("nan")
            ok = "ok" if t_pre and 1000 * med <= TARGET_MS[name] else "MISS"
            stats = (f"{statistics.median(gaps):10.2f} {statistics.median(rel):25.2f} {max(rel):6.2f} {min(rel):6.2f}"
                     if rel else f"{'-':>10} {'-':>25} {'-':>6} {'-':>6}")
            print(f"{name:8} {param:8} {ms(med):>10} {TARGET_MS[name]:>5}{ok:>2} {ms(statistics.median(t_fin)):>9} "
                  f"{ms(statistics.median(t_plan)):>9} | {stats}  {shown}/{len(t_fin)}")
    print("   preview ms: slider move -> preview result (LP relaxation for the bound + LP with the old boxes +")
    print("   unicycle + spec check); final ms: -> refined result (preview + full MILP, which starts from the preview's")
    print("   solution, MilpSettings.warm_start); plan() ms: the same full MILP once more alone (compiled already,")
    print("   started from the last solution; part 1: the first re-plan).")
    print("   gap cert: (J_preview - LP bound) / J_preview; J prev/final: the preview's J against the refined J")
    print("   (negative: the preview was better, both within the MILP's 1 % gap of the optimum)")
    print(f"   {load()}")


def _supersede_once(scenario, interrupt: bool) -> tuple[float, float, int]:
    """(s to the new plan's start, s to its result, solves interrupted) for one superseded plan."""
    from tlnav_lib.apps.widgets import PlaygroundApp

    queue: list = []
    app = PlaygroundApp(PlaygroundController(scenario), stage="milp", background=True, post=queue.append,
                        call_later=lambda delay, fn: None, interrupt=interrupt)
    starts: dict = {}
    real = app.ctl.run_plan

    def run_plan(job, preview=False):
        starts.setdefault(id(job), time.perf_counter())
        return real(job, preview=preview)

    app.ctl.run_plan = run_plan
    try:
        app.request_plan()
        token, first = app._cancel, app._job
        while not (token.started >= 2 and token._running):  # the first MILP (after its LP relaxation) runs
            time.sleep(0.002)
        time.sleep(0.2)
        app.ctl.set_param("q1", app.ctl.get_param("q1") + 1.0)
        t0 = time.perf_counter()
        app.request_plan()
        while app.busy or queue:
            if queue:
                queue.pop(0)()
            else:
                time.sleep(0.002)
        t_start = min(t for k, t in starts.items() if k != id(first))
        return t_start - t0, time.perf_counter() - t0, app.solves_interrupted
    finally:
        app._executor.shutdown(wait=True)


def supersede_table(repeat: int) -> None:
    print(f"== a plan superseded while its MILP runs (worker thread), median of {repeat} ==")
    print(f"   {load()}")
    print(f"{'map':9} {'interrupt':>9} {'to new start s':>14} {'to new result s':>15}  interrupted  (each start)")
    for name, scen in (("complex", paper_scenario("complex")),
                       ("berlin", load_scenario(REPO / "data" / "scenarios" / "berlin_3goals.toml"))):
        for interrupt in (False, True):
            runs = [_supersede_once(scen, interrupt) for _ in range(repeat)]
            print(f"{name:9} {str(interrupt):>9} {statistics.median(r[0] for r in runs):14.3f} "
                  f"{statistics.median(r[1] for r in runs):15.2f}  {sum(r[2] for r in runs):>4}/{len(runs)}"
                  f"        ({', '.join(f'{r[0]:.3f}' for r in runs)})")
    print(f"   {load()}")


def _harness():
    spec = importlib.util.spec_from_file_location("tlnav_browser_harness", REPO / "tests" / "apps" / "test_browser.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _complex_page(h, browser, sync_api, base, token):
    """A JupyterLab page with the playground open, its events timed, and the Complex map loaded."""
    page = browser.new_page(viewport={"width": 1400, "height": 1700})
    page.set_default_timeout(120_000)
    h.open_playground(page, base, token, sync_api)
    h.instrument(page)
    page.select_option(".tlnav-map select", label="Complex (paper, Example B)")
    page.wait_for_function("() => document.querySelector('.tlnav-status').innerText.includes('loaded Complex')")
    page.locator(".tlnav-figure").scroll_into_view_if_needed()
    return page


def first_result_latency(page, action, timeout_ms: int = 120_000) -> float:
    """Seconds from ``action()``'s input event to the first status line with a result: the live
    preview's (``preview (J within …)``) or, without one, the finished plan's."""
    mark = page.evaluate("() => ({s: __tl.status.length, i: __tl.inputs.length})")
    action()
    pattern = "/preview \\(J within|done in|error|failed|no plan|not planned/"
    page.wait_for_function(f"(m) => __tl.status.slice(m.s).some(x => {pattern}.test(x[1]))", arg=mark,
                           timeout=timeout_ms)
    return page.evaluate(f"""(m) => {{
        const x = __tl.status.slice(m.s).find(x => {pattern}.test(x[1]));
        return (x[0] - __tl.inputs[m.i][1]) / 1000; }}""", mark)


def browser_table(repeat: int) -> None:
    from playwright import sync_api

    h = _harness()
    print(f"== browser (JupyterLab + headless Chromium, timed in the page), median of {repeat} ==")
    print(f"   {load()}")
    rows, previews = [], []
    with h.jupyterlab_server() as (base, token), sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(h.CHROMIUM), args=h.CHROMIUM_ARGS)
        try:
            page = _complex_page(h, browser, sync_api, base, token)
            lat = [h.plot_latency(page, lambda: page.click(".tlnav-plan")) for _ in range(repeat)]
            rows.append(("Plan click -> plot, Complex", lat))
            page.click(".tlnav-auto-replan input")  # turning it on plans once (the result is current)
            page.wait_for_timeout(3000)
            for param, key in (("q1", "ArrowRight"), ("q2", "ArrowRight"), ("rho_min", "ArrowRight")):
                handle = page.locator(f".tlnav-{param} .noUi-handle")
                handle.scroll_into_view_if_needed()
                lat, first = [], []
                for k in range(repeat):
                    handle.focus()
                    step = key if k % 2 == 0 else "ArrowLeft"  # back and forth around the default
                    lat.append(h.plot_latency(page, lambda step=step: page.keyboard.press(step)))
                for k in range(repeat):
                    handle.focus()
                    step = key if k % 2 == 0 else "ArrowLeft"
                    first.append(first_result_latency(page, lambda step=step: page.keyboard.press(step)))
                    page.wait_for_function("() => /done in|error/.test(document.querySelector('.tlnav-status')"
                                           ".innerText)", timeout=120_000)
                    page.wait_for_timeout(1500)
                rows.append((f"{param} slider key -> plot, Complex", lat))
                previews.append((param, first))
            page.click(".tlnav-auto-replan input")
            page.select_option(".tlnav-map select", label="Empty grid")
            page.wait_for_function("() => document.querySelector('.tlnav-status').innerText.includes('loaded Empty')")
            page.click(".tlnav-mode button:text-is('paint')")
            strokes = []
            for k in range(repeat):
                col = 8.5 + 3 * k
                page.wait_for_timeout(3000)  # each stroke starts on an idle kernel
                strokes.append(h.stroke_latency(page, (col, 0.5), (col, 15.5), (col, 14.5)))
        finally:
            browser.close()
    print(f"{'what':38} {'status done s':>13} {'plot drawn s':>12} {'spinner':>8}")
    for what, lat in rows:
        done = statistics.median(x["done_s"] for x in lat)
        plot = [x["plot_s"] for x in lat if x["plot_s"] is not None]
        shown = sum(bool(x["spinner"]) for x in lat)
        print(f"{what:38} {done:13.2f} {statistics.median(plot) if plot else float('nan'):12.2f} "
              f"{shown:>5}/{len(lat)}")
    for param, first in previews:
        print(f"{param + ' slider key -> first result':38} {statistics.median(first):13.2f} {'':12}   "
              f"(the live preview's status line; each: {', '.join(f'{s:.2f}' for s in first)})")
    print(f"{'paint stroke mouse-up -> drawn':38} {'':13} {statistics.median(strokes):12.2f}   "
          f"(each: {', '.join(f'{s:.2f}' for s in strokes)})")
    print("   target: plot <= 0.5 s after the slider or Plan on Complex; stroke <= 0.5 s")
    print(f"   {load()}")


#: Kernel-side probes for part 2b, run in the notebook's kernel (``app`` is the notebook's playground).
KERNEL_PROBE = r"""
import time as _t, threading as _th
_tl_log = []
def _tl_wrap(obj, name, tag):
    real = getattr(obj, name)
    def timed(*a, **k):
        t0 = _t.perf_counter()
        try:
            return real(*a, **k)
        finally:
            _tl_log.append((tag + ("-preview" if k.get("preview") else ""), t0, _t.perf_counter()))
    setattr(obj, name, timed)
for _n, _tag in (("_param_changed", "input"), ("request_plan", "request"), ("_preview_finished", "show-preview"),
                 ("_plan_finished", "show-final"), ("redraw", "redraw"), ("_refresh_state", "widgets"),
                 ("_fast_frame", "fast frame"), ("_after_edit", "after edit")):
    _tl_wrap(app, _n, _tag)
_tl_wrap(app.ctl, "run_plan", "compute")
_tl_wrap(app.canvas, "draw", "render")
_tl_wrap(app.canvas, "get_diff_image", "png")
_tl_wrap(app.canvas.manager, "refresh_all", "send")
print("probes on")
"""


def _kernel_client(base: str, token: str):
    """A second client of the notebook's kernel (its connection file, from the server's REST API)."""
    import json
    import urllib.request

    from jupyter_client import BlockingKernelClient
    from jupyter_core.paths import jupyter_runtime_dir

    with urllib.request.urlopen(f"{base}/api/kernels?token={token}", timeout=5) as r:
        (kernel,) = json.load(r)
    kc = BlockingKernelClient(connection_file=str(Path(jupyter_runtime_dir()) / f"kernel-{kernel['id']}.json"))
    kc.load_connection_file()
    kc.start_channels()
    kc.wait_for_ready(timeout=60)
    return kc


def _kernel_eval(kc, code: str) -> str:
    out: list = []

    def hook(msg):
        if msg["msg_type"] == "stream":
            out.append(msg["content"]["text"])
        elif msg["msg_type"] == "error":
            out.append("\n".join(msg["content"]["traceback"]))

    kc.execute_interactive(code, output_hook=hook, timeout=120)
    return "".join(out)


def _split(log: list) -> dict:
    """Seconds of each part of one re-plan, from the kernel's probe log (entries after one input)."""
    log = sorted(log, key=lambda e: e[1])
    t0 = log[0][1]

    def first(tag):
        return next((e for e in log if e[0] == tag), None)

    def total(tag, inside=None):
        return sum(e[2] - e[1] for e in log if e[0] == tag and (inside is None or inside[1] <= e[1] <= inside[2]))

    req, pre, full = first("request"), first("compute-preview"), first("compute")
    show_p, show_f = first("show-preview"), [e for e in log if e[0] == "show-final"][-1:]
    show_f = show_f[0] if show_f else None
    out = {"input handled": log[0][2] - t0,
           "  input redraw": total("redraw", log[0]),
           "  input widgets": total("widgets", log[0]),
           "debounce (after input)": (req[1] - log[0][2]) if req else float("nan"),
           "preview compute": (pre[2] - pre[1]) if pre else 0.0,
           "full compute": (full[2] - full[1]) if full else float("nan"),
           "wait for loop": (show_f[1] - full[2]) if (full and show_f) else float("nan"),
           "final frame": (show_f[2] - show_f[1]) if show_f else float("nan"),
           "  widgets": total("widgets", show_f) if show_f else float("nan"),
           "  redraw": total("redraw", show_f) if show_f else float("nan"),
           "  fast frame": total("fast frame", show_f) if show_f else float("nan"),
           "  render": total("render", show_f) if show_f else float("nan"),
           "  png": total("png", show_f) if show_f else float("nan"),
           "  send": total("send", show_f) if show_f else float("nan"),
           "kernel input -> sent": (show_f[2] - t0) if show_f else float("nan"),
           "preview frame sent": (show_p[2] - t0) if show_p else float("nan"),
           "renders": sum(e[0] == "render" for e in log), "frames": sum(e[0] == "send" for e in log)}
    return out


def browser_breakdown(repeat: int) -> None:
    from playwright import sync_api

    h = _harness()
    print(f"== browser breakdown (JupyterLab + headless Chromium + kernel probes), median of {repeat} ==")
    print(f"   {load()}")
    rows = []
    with h.jupyterlab_server() as (base, token), sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(h.CHROMIUM), args=h.CHROMIUM_ARGS)
        kc = None
        try:
            page = _complex_page(h, browser, sync_api, base, token)
            kc = _kernel_client(base, token)
            assert "probes on" in _kernel_eval(kc, KERNEL_PROBE)
            h.plot_latency(page, lambda: page.click(".tlnav-plan"))  # warm
            page.click(".tlnav-auto-replan input")
            page.wait_for_timeout(3000)
            handle = page.locator(".tlnav-q1 .noUi-handle")
            handle.scroll_into_view_if_needed()
            for k in range(repeat):
                handle.focus()
                n = int(_kernel_eval(kc, "print(len(_tl_log))"))
                step = "ArrowRight" if k % 2 == 0 else "ArrowLeft"
                lat = h.plot_latency(page, lambda step=step: page.keyboard.press(step))
                log = eval(_kernel_eval(kc, f"print([e for e in _tl_log[{n}:]])"))  # noqa: S307 - our own repr
                t_in = next(e[1] for e in log if e[0] == "input")
                log = [e for e in log if e[1] >= t_in]
                part = _split(log)
                part["browser key -> plot"] = lat["plot_s"]
                part["rest (websocket, front end)"] = lat["plot_s"] - part["kernel input -> sent"]
                rows.append(part)
                page.wait_for_timeout(1500)
        finally:
            if kc is not None:
                kc.stop_channels()
            browser.close()
    print(f"{'q1 slider key -> final plot, Complex':38} {'median s':>9}   (each)")
    for key in rows[0]:
        vals = [r[key] for r in rows]
        med = statistics.median(vals)
        print(f"{key:38} {med:9.3f}   ({', '.join(f'{v:.3f}' for v in vals)})")
    print(f"   {load()}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="changes per parameter (median)")
    ap.add_argument("--browser", action="store_true", help="also time the notebook in headless Chromium")
    ap.add_argument("--supersede", action="store_true", help="also time a superseded plan (part 1c)")
    ap.add_argument("--breakdown", action="store_true", help="also split the browser latency with kernel probes (2b)")
    ap.add_argument("--no-replan", action="store_true", help="skip part 1 (the controller's re-plans)")
    ap.add_argument("--no-preview", action="store_true", help="skip part 1b (live preview, then the full MILP)")
    args = ap.parse_args(argv)
    if not args.no_replan:
        replan_table(max(1, min(args.repeat, len(CHANGES["q1"]))))
    if not args.no_preview:
        preview_table(max(1, min(args.repeat, len(CHANGES["q1"]))))
    if args.supersede:
        supersede_table(max(1, args.repeat))
    if args.browser:
        browser_table(max(1, args.repeat))
    if args.breakdown:
        browser_breakdown(max(1, args.repeat))


if __name__ == "__main__":
    main()
