"""The playground's HTML pieces: the status line, the metrics tables and the result panel."""

from __future__ import annotations

import html
from typing import TYPE_CHECKING, Iterable

from .playground import format_number, result_summary

if TYPE_CHECKING:
    from .playground import PlaygroundResult, Status

__all__ = ["STATUS_COLORS", "status_html", "metrics_html", "result_html"]


#: Colours of the status kinds.
STATUS_COLORS = {"info": "#333", "busy": "#a60", "ok": "#070", "warning": "#a60", "error": "#b00"}


# The spinner shows only for plans longer than 0.3 s (a delayed fade-in); the upload button's
# label is drawn by CSS because ipywidgets always appends the file count "(1)" to it.
_CSS = """<style>
.tlnav-spinner{display:inline-block;width:11px;height:11px;margin-right:6px;vertical-align:-1px;
  border:2px solid #a60;border-right-color:transparent;border-radius:50%;opacity:0;
  animation:tlnav-spin .8s linear infinite,tlnav-show 0s .3s forwards}
@keyframes tlnav-spin{to{transform:rotate(360deg)}}
@keyframes tlnav-show{to{opacity:1}}
.tlnav-busy-text{opacity:0;animation:tlnav-show 0s .3s forwards;color:#a60;font-size:12px}
.tlnav-upload{font-size:0 !important}
.tlnav-upload i{font-size:var(--jp-widgets-font-size,13px)}
.tlnav-upload::after{content:"Upload map";font-size:var(--jp-widgets-font-size,13px);margin-left:4px}
.tlnav-stale-badge{background:#fff3cd;border:1px solid #e0b84c;color:#6b4e00;padding:2px 8px;
  border-radius:4px;display:inline-block}
.tlnav-result-stale{opacity:.45}
.tlnav-metrics-table td{padding:1px 6px;line-height:1.35}
.tlnav-pass{color:#070} .tlnav-fail{color:#b00}
</style>"""


def status_html(status: Status) -> str:
    """The status line as HTML (class ``tlnav-status-<kind>``; a spinner while busy).

    Parameters
    ----------
    status : Status
        The controller's status line (:class:`~tlnav_lib.apps.playground.Status`); its text is
        escaped, and shown preformatted when it has several lines (a caret under a spec error).
    """
    color = STATUS_COLORS.get(status.kind, "#333")
    body = html.escape(status.text)
    if "\n" in status.text:
        body = f"<pre style='margin:0;color:{color};white-space:pre-wrap'>{body}</pre>"
    spin = "<span class='tlnav-spinner'></span>" if status.kind == "busy" else ""
    return f"<span class='tlnav-status-{status.kind}' style='color:{color}'>{spin}{body}</span>"


def metrics_html(rows: Iterable[tuple] | dict[str, object], columns: int = 2) -> str:
    """A compact HTML table of ``rows``: ``(name, text)`` or ``(name, text, kind)``, or a dict.

    Parameters
    ----------
    rows : sequence of tuple or dict
        ``(name, text)`` or ``(name, text, kind)`` rows, kind ``"ok"`` or ``"fail"`` colouring
        the value (as :func:`~tlnav_lib.apps.playground.result_summary` returns them); or a dict
        ``{name: value}``, numbers shown with :func:`~tlnav_lib.apps.playground.format_number`.
    columns : int, optional
        Name/value column pairs side by side (default 2); the rows fill them column by column.
    """
    items = [(k, format_number(v) if not isinstance(v, str) else v) for k, v in rows.items()] \
        if isinstance(rows, dict) else list(rows)
    n = -(-len(items) // columns) if items else 0
    trs = []
    for r in range(n):
        tds = []
        for c in range(columns):
            k = c * n + r
            if k < len(items):
                name, text, *kind = items[k]
                cls = {"ok": " class='tlnav-pass'", "fail": " class='tlnav-fail'"}.get(kind[0] if kind else "", "")
                tds.append(f"<td>{html.escape(name)}</td>"
                           f"<td style='padding-right:22px'><b{cls}>{html.escape(text)}</b></td>")
        trs.append("<tr>" + "".join(tds) + "</tr>")
    return (f"<table class='tlnav-metrics-table' style='font-size:12px;border-collapse:collapse'>"
            f"{''.join(trs)}</table>")


def result_html(result: PlaygroundResult | None, stale: bool = False) -> str:
    """The result panel: what a researcher reads first, then the pipeline's warnings.

    Parameters
    ----------
    result : PlaygroundResult or None
        The result shown; None gives "no plan yet".
    stale : bool, optional
        Mark the panel out of date (CSS class ``tlnav-result-stale``: dimmed); default False.
    """
    if result is None:
        return "<i>no plan yet: press Plan</i>"
    out = metrics_html(result_summary(result), columns=2)
    if result.warnings:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in result.warnings)
        out += (f"<div style='font-size:12px;color:#a60;margin-top:2px'>warnings:"
                f"<ul style='margin:0;padding-left:18px'>{items}</ul></div>")
    cls = "tlnav-result tlnav-result-stale" if stale else "tlnav-result"
    return f"<div class='{cls}'>{out}</div>"
