"""Oracles shared by the tests: independent of tlnav's own checks.

Plain numpy on densely resampled zero-order-hold arcs, brute-force distances over every wall
cell (the one copy every test file uses), and Spot for the LTL semantics of a label word (only
the Spot oracles need Spot; a test using them is skipped with the reason where it is missing).
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.logic.stl import Always, And, Eventually, Implies, Not, Num, Or, Predicate, Until, Var
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings, Region, Scenario

try:
    import spot
except ImportError:  # the Spot oracles skip; the numpy ones work without it
    spot = None

#: Points per ZOH step where the arcs are resampled (plus every sample itself).
DENSE = 20


def make_scenario(occ, start, regions, spec, *, rho_min=0.2, inflate=0.0, **controller) -> Scenario:
    """A scenario from an occupancy array (``occ[i, j]``, 1 m cells) and ``{name: (x0, x1, y0, y1)}``."""
    gm = GridMap(np.asarray(occ, bool), 1.0)
    return Scenario(name="test", grid_map=gm, inflate_radius=float(inflate), inflated_map=gm.inflate(float(inflate)),
                    start=tuple(map(float, start)), regions={n: Region(n, Box(*b)) for n, b in regions.items()},
                    spec=spec, controller=ControllerSettings(rho_min=rho_min, **controller))


def dense_zoh(tr, dt: float, per_step: int = DENSE):
    """Positions along the exact ZOH arcs: ``(M, 2)`` points and the sample index of each point's step.

    Every sample ``k`` is included (at ``τ = 0`` of its step; the last sample at the end).
    """
    x, y, vx, vy = (np.asarray(getattr(tr, k), float) for k in ("x", "y", "vx", "vy"))
    ax, ay = np.asarray(tr.ax, float), np.asarray(tr.ay, float)
    H = len(x) - 1
    if H == 0:
        return np.array([[x[0], y[0]]]), np.zeros(1, int)
    tau = np.linspace(0.0, dt, per_step, endpoint=False)[None, :]
    px = x[:-1, None] + vx[:-1, None] * tau + 0.5 * ax[:, None] * tau ** 2
    py = y[:-1, None] + vy[:-1, None] * tau + 0.5 * ay[:, None] * tau ** 2
    pts = np.vstack([np.stack([px.ravel(), py.ravel()], axis=1), [[x[-1], y[-1]]]])
    step = np.concatenate([np.repeat(np.arange(H), per_step), [H]])
    return pts, step


def brute_force_wall_distance(grid_map, points):
    """Distance (m) from each point to the nearest wall square, by checking every wall cell."""
    s = grid_map.cell_size
    walls = np.argwhere(grid_map.occupied).astype(float) * s  # lower-left corners
    p = np.asarray(points, float)
    if not len(walls):
        return np.full(len(p), np.inf)
    out = np.empty(len(p))
    for a in range(0, len(p), 2048):  # chunks: points x walls can be large
        q = p[a:a + 2048, None, :]
        gap = np.maximum(np.maximum(walls[None] - q, q - walls[None] - s), 0.0)
        out[a:a + 2048] = np.sqrt((gap ** 2).sum(axis=2)).min(axis=1)
    return out


def edge_distance(grid_map, points):
    """Distance (m) from each point to the map's edge (which counts as a wall)."""
    p = np.asarray(points, float)
    w, h = grid_map.nx * grid_map.cell_size, grid_map.ny * grid_map.cell_size
    return np.minimum(np.minimum(p[:, 0], w - p[:, 0]), np.minimum(p[:, 1], h - p[:, 1]))


def spot_word(word, atoms):
    """A tlnav LabelWord (prefix/loop of frozensets) as a Spot word, every atom assigned in every letter."""
    pytest.importorskip("spot")
    def letter(a):
        return " & ".join(p if p in a else f"!{p}" for p in atoms) if atoms else "1"

    cycle = "cycle{" + "; ".join(letter(a) for a in word.loop) + "}"
    if word.prefix:
        return spot.parse_word("; ".join(letter(a) for a in word.prefix) + "; " + cycle)
    return spot.parse_word(cycle)


def spot_holds(spec: str, word, atoms) -> bool:
    """Whether the Spot word of ``word`` satisfies ``spec`` (Spot's own translation and product)."""
    pytest.importorskip("spot")
    return spot.translate(spot.formula(spec)).intersects(spot_word(word, atoms).as_automaton())

# ---- STL: our AST in rtamt's syntax, and rtamt's robustness (the oracle for logic.stl and the STL MILP) ----
def _rtamt_expr(e) -> str:
    if isinstance(e, Var):
        return e.name
    if isinstance(e, Num):
        return f"({e.value!r})" if e.value >= 0 else f"(0 - {-e.value!r})"
    return f"({_rtamt_expr(e.left)} {e.op} {_rtamt_expr(e.right)})"


def rtamt_text(f) -> str:
    """Our AST in rtamt's syntax (written independently of ``str(f)``)."""
    def iv(lo, hi):
        return "" if hi is None else f"[{lo},{hi}]"
    if isinstance(f, Predicate):
        return f"({_rtamt_expr(f.lhs)} {f.op} {_rtamt_expr(f.rhs)})"
    if isinstance(f, Not):
        return f"not({rtamt_text(f.arg)})"
    if isinstance(f, And):
        return f"(({rtamt_text(f.left)}) and ({rtamt_text(f.right)}))"
    if isinstance(f, Or):
        return f"(({rtamt_text(f.left)}) or ({rtamt_text(f.right)}))"
    if isinstance(f, Implies):
        return f"(({rtamt_text(f.left)}) -> ({rtamt_text(f.right)}))"
    if isinstance(f, Always):
        return f"always{iv(f.lo, f.hi)}({rtamt_text(f.arg)})"
    if isinstance(f, Eventually):
        return f"eventually{iv(f.lo, f.hi)}({rtamt_text(f.arg)})"
    if isinstance(f, Until):
        return f"(({rtamt_text(f.left)}) until{iv(f.lo, f.hi)} ({rtamt_text(f.right)}))"
    raise TypeError(f)


def rtamt_robustness(text: str, signals: dict[str, np.ndarray]) -> np.ndarray:
    import rtamt  # the independent STL robustness oracle

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in signals:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.parse()
    n = len(next(iter(signals.values())))
    data = {"time": list(range(n))}
    data.update({k: [float(v) for v in vals] for k, vals in signals.items()})
    return np.array([value for _, value in spec.evaluate(data)], dtype=float)


def fuzz_campaign():
    """``benchmarks/fuzz_campaign.py`` as a module (needs Spot): issue 28's task generator and its oracles.

    ``grid_product_oracle(task)`` ("sure" / "tight": satisfiable, "unsat", "unclear": a transition
    system built from the map and the boxes, Spot's automaton and Spot's emptiness check of the
    product), ``recheck_exit0(task, json)`` (dense ZOH arcs, Spot on their word, brute-force
    clearance), ``make_task``, ``campaign``; see the module's docstring.
    """
    import importlib.util
    import sys
    from pathlib import Path

    pytest.importorskip("spot")
    if "fuzz_campaign" not in sys.modules:
        path = Path(__file__).resolve().parent.parent / "benchmarks" / "fuzz_campaign.py"
        spec = importlib.util.spec_from_file_location("fuzz_campaign", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules["fuzz_campaign"] = module
    return sys.modules["fuzz_campaign"]
