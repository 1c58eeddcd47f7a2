"""The hostile-input fuzz campaign: random tasks of the campaign's kinds, judged by oracles outside tlnav.

Run: ``python benchmarks/fuzz_campaign.py --n 300 --seed 0 --out /tmp/fuzz-out``; after a fix, the same
seed gives the same tasks (the generator uses no tlnav code), and ``--rerun /tmp/fuzz-out`` plans and
judges the saved failing cases again.

Tasks (:func:`make_task`): random small text-grid maps (open, random wall blocks, corridors) and
crops of the MovingAI maps in ``tlnav_lib/data/maps/movingai/``; 2-4 regions at random real
coordinates (not aligned with cells: some tiny, some exactly one cell, some nested in or
overlapping another); starts anywhere free, a third of them exactly ``rho_min`` from a wall; the
spec templates of :data:`TEMPLATES` (reach-avoid, any order, ordered, ``G F`` patrol, ``F G``,
until, negated until, conditional avoid, ``X`` forms), half of them with ``& G !obstacle``; random
controller settings in sane ranges. Every task is planned through the real command line
(``tlnav_lib.apps.cli.main(["plan", "scen.toml", "--out", "r.json"])`` in a child process that
imports tlnav once: 60 s per task, 4 GB; ``--mode subprocess``: ``python -m tlnav_lib plan`` per task;
``--mode inprocess``: the test's fast mode, no limits).

Oracles (nothing of tlnav's planner or checker is used: the maps and boxes are re-read from the
task's own files; Spot decides every LTL question):

* **grid product** (:func:`grid_product_oracle`): a transition system built here from the map
  and the boxes, Spot's automaton of the spec (``spot.translate``) and Spot's emptiness check of
  their product. The word of a motion is the word of labels with repeats removed (tlnav's
  documented semantics, so ``X`` is "at the next change of label"). *Conservative*: motions are
  polylines through cell centres (and straight from the start to nearby centres); each segment's
  word is computed exactly (closed boxes, interval clipping) and kept only where it is robust (the
  same word for the segment shifted ``EPS`` cells either side), and only cells whose centre has
  clearance >= ``rho_min + margin`` (``margin`` = the cell's diagonal: *sure*, or half of it
  plus a tenth of a cell: *tight*; half a cell, so that the polyline itself keeps ``rho_min``: *edge*). A non-empty product proves the task satisfiable (the polyline,
  flown exactly and stopping at its corners, is such a motion); the margin is room for the tracker.
  *Permissive* (``X``-free specs only): every cell any point of which is ``rho_min`` clear, every
  letter met anywhere in the closed cell, moves between 8-neighbours; an empty product proves
  the task unsatisfiable.
* **exit-0 re-check** (:func:`recheck_exit0`): the JSON trajectory's zero-order-hold arcs
  resampled (``DENSE`` points per step), labelled by the boxes (and ``obstacle`` by the inflated
  map computed here), the word (with the tracked loop) decided by Spot; brute-force distances to
  every wall square and to the map's edge >= ``rho_min``.

Outcome classes: ``ok`` (exit 0, re-check passed), ``wrong0`` (exit 0, re-check failed),
``refused_false`` (exit 1, conservative proof with the full diagonal), ``refused_false_tight``
(exit 1, a proof with the tight margin only: satisfiable too, with less room for the tracker),
``refused_false_edge`` (exit 1, a proof whose centre polyline keeps exactly ``rho_min``: satisfiable,
with no room for the tracker), ``refused_true`` (exit 1, permissive proof of unsatisfiability),
``refused_unclear``, ``rejected_by_rule`` (exit 2: "region … contains no cell centre" or "lies
entirely inside walls", tlnav's rules for regions; the generator avoids the second), ``exit2``, ``exit3``, ``traceback`` (another exit status, or "Traceback" on
stderr), ``timeout`` (60 s or the memory limit). Failures (written to ``--out``, one folder per
case with ``scen.toml``, its map, ``cmd.sh``, ``stderr.txt`` and ``why.txt``): ``wrong0``,
``oracle_disagrees`` (an exit 0 that passed the re-check, or a conservative proof, while the
permissive product is empty: one of the oracles is wrong),
``refused_false``, ``exit3``, ``traceback``, ``timeout`` and ``exit2`` (every generated task is a
valid scenario).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import spot

ROOT = Path(__file__).resolve().parent.parent
MOVINGAI = ROOT / "tlnav_lib" / "data" / "maps" / "movingai"

#: Spec templates over regions a, b, c (a kind name: its formulas, one picked at random).
TEMPLATES = {
    "reach_avoid": ["F a & G !b"],
    "any_order": ["F a & F b", "F a & F b & F c"],
    "ordered": ["F(a & F b)", "F(a & F(b & F c))"],
    "patrol": ["G F a & G F b"],
    "FG": ["F G a"],
    "until": ["a U b"],
    "neg_until": ["!a U b"],
    "cond_avoid": ["F a & F b & G(a -> !c)"],
    "next": ["F(a & X b)", "X !a & F b & F a", "X a & F b", "F b & X X a"],
}
MAP_KINDS = ("open", "blocks", "corridor", "movingai")
#: Points per zero-order-hold step of the exit-0 re-check.
DENSE = 100
#: Robustness shift of a segment (in cells) for the conservative oracle.
EPS = 0.05
FAILURES = ("wrong0", "oracle_disagrees", "refused_false", "exit3", "traceback", "timeout", "exit2")
CLASSES = ("ok", "wrong0", "oracle_disagrees", "refused_false", "refused_false_tight", "refused_false_edge", "refused_true", "refused_unclear",
           "rejected_by_rule", "exit2", "exit3", "traceback", "timeout")


# ------------------------------------------------------------------------------ maps
def text_map(occ: np.ndarray) -> str:
    """``occ[i, j]`` (column i, row j from the bottom) as the text format: first line = top row."""
    nx, ny = occ.shape
    return "\n".join("".join("#" if occ[i, j] else "." for i in range(nx)) for j in range(ny - 1, -1, -1)) + "\n"


def read_text_map(text: str) -> np.ndarray:
    """The text format read back here (``#``/``@`` wall): ``occ[i, j]``, j from the bottom."""
    rows = [r for r in text.splitlines() if r.strip()]
    ny, nx = len(rows), len(rows[0])
    occ = np.zeros((nx, ny), bool)
    for r, line in enumerate(rows):
        for i, ch in enumerate(line):
            occ[i, ny - 1 - r] = ch in "#@"
    return occ


_MAI: dict = {}


def movingai_rows(path: Path) -> list[str]:
    """A MovingAI ``.map`` file's rows (``.``, ``G``, ``S`` free; anything else a wall), as read here."""
    if path not in _MAI:
        lines = path.read_text().splitlines()
        k = next(i for i, s in enumerate(lines) if s.strip() == "map")
        _MAI[path] = ["".join("." if ch in ".GS" else "#" for ch in s) for s in lines[k + 1:] if s]
    return _MAI[path]


def random_map(rng, kind: str) -> np.ndarray:
    if kind == "movingai":
        maps = sorted(MOVINGAI.glob("*.map"))
        for _ in range(50):
            rows = movingai_rows(maps[int(rng.integers(len(maps)))])
            w, h = (int(x) for x in rng.integers(12, 25, 2))
            r0, c0 = int(rng.integers(0, len(rows) - h)), int(rng.integers(0, len(rows[0]) - w))
            occ = read_text_map("\n".join(r[c0:c0 + w] for r in rows[r0:r0 + h]))
            if (~occ).mean() > 0.5:
                return occ
        kind = "blocks"
    nx, ny = (int(x) for x in rng.integers(8, 17, 2))
    occ = np.zeros((nx, ny), bool)
    if kind == "blocks":
        for _ in range(int(rng.integers(1, 6))):
            i, j = int(rng.integers(0, nx)), int(rng.integers(0, ny))
            w, h = (int(x) for x in rng.integers(1, 4, 2))
            occ[i:i + w, j:j + h] = True
    elif kind == "corridor":  # walls everywhere but a few straight corridors 2-4 cells wide
        occ[:] = True
        for _ in range(int(rng.integers(2, 5))):
            wd = int(rng.integers(2, 7))
            if rng.random() < 0.5:
                j = int(rng.integers(0, max(1, ny - wd)))
                occ[:, j:j + wd] = False
            else:
                i = int(rng.integers(0, max(1, nx - wd)))
                occ[i:i + wd, :] = False
    return occ


# ------------------------------------------------------------------------------ geometry (oracle side)
def wall_squares(occ: np.ndarray, s: float) -> np.ndarray:
    return np.argwhere(occ).astype(float) * s


def clearance(occ: np.ndarray, s: float, points) -> np.ndarray:
    """Brute-force distance of each point to the nearest wall square and to the map's edge."""
    p = np.asarray(points, float).reshape(-1, 2)
    walls = wall_squares(occ, s)
    w, h = occ.shape[0] * s, occ.shape[1] * s
    out = np.minimum(np.minimum(p[:, 0], w - p[:, 0]), np.minimum(p[:, 1], h - p[:, 1]))
    for a in range(0, len(p), 1024):
        if not len(walls):
            break
        q = p[a:a + 1024, None, :]
        gap = np.maximum(np.maximum(walls[None] - q, q - walls[None] - s), 0.0)
        out[a:a + 1024] = np.minimum(out[a:a + 1024], np.sqrt((gap ** 2).sum(axis=2)).min(axis=1))
    return out


def segment_clearance(occ: np.ndarray, s: float, p, q) -> float:
    """The exact least clearance along the segment p -> q: the distance to each wall square is convex
    along the segment (ternary search, all squares at once); the distance to the edge is linear."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    d = q - p
    w, h = occ.shape[0] * s, occ.shape[1] * s
    best = min(min(v[0], w - v[0], v[1], h - v[1]) for v in (p, q))
    walls = wall_squares(occ, s)
    if not len(walls):
        return float(best)

    def dist(t):
        x = p[None] + t[:, None] * d[None]
        gap = np.maximum(np.maximum(walls - x, x - walls - s), 0.0)
        return np.sqrt((gap ** 2).sum(axis=1))

    lo, hi = np.zeros(len(walls)), np.ones(len(walls))
    for _ in range(100):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        left = dist(m1) <= dist(m2)
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    return float(min(best, dist(lo).min(), dist(np.zeros(len(walls))).min(), dist(np.ones(len(walls))).min()))


def centres(shape, s):
    i, j = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    return np.stack([(i + 0.5) * s, (j + 0.5) * s], axis=-1).reshape(-1, 2)


def inflated_walls(occ: np.ndarray, s: float, r: float) -> np.ndarray:
    """The documented inflation: a cell is a wall when its centre is closer than ``r`` to a wall or the edge."""
    if r == 0:
        return occ.copy()
    d = clearance(occ, s, centres(occ.shape, s)).reshape(occ.shape)
    return occ | (d < r)


class Labeller:
    """Letters of points, tlnav's documented semantics: the set of the spec's own regions (closed
    boxes) a point is in, plus ``obstacle`` where its clearance to the raw map's walls (and edge) is
    below ``rho_min`` (``check.spec_check``'s definition; 1e-9 m of rounding allowed). A region the
    spec does not name changes no letter (docs/spec_language.md, on ``X``); repeats are removed on
    these letters.
    """

    def __init__(self, regions: dict, spec_atoms, occ: np.ndarray, s: float, rho_min: float):
        self.atoms = sorted(spec_atoms)
        self.boxes = {n: b for n, b in regions.items() if n in self.atoms}
        self.occ, self.s, self.rho = occ, s, rho_min

    def labels(self, pts) -> list:
        p = np.asarray(pts, float).reshape(-1, 2)
        cols = {}
        for n, (x0, x1, y0, y1) in self.boxes.items():
            cols[n] = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        cols["obstacle"] = clearance(self.occ, self.s, p) < self.rho - 1e-9  # "exactly rho_min" in decimals
        names = list(cols)
        m = np.stack([cols[n] for n in names], axis=1)
        return [frozenset(n for n, v in zip(names, row) if v) for row in m]

    def project(self, letter) -> frozenset:
        return frozenset(letter) & frozenset(self.atoms)

    def segment_word(self, p, q) -> tuple:
        """The exact word (repeats removed) of the straight segment p -> q (boxes clipped exactly;
        ``obstacle`` only at the probes: the callers keep segments whose clearance is >= rho_min)."""
        p, q = np.asarray(p, float), np.asarray(q, float)
        d = q - p
        ts = {0.0, 1.0}
        for x0, x1, y0, y1 in self.boxes.values():
            for k, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
                if d[k] != 0:
                    for v in (lo, hi):
                        t = (v - p[k]) / d[k]
                        if 0 < t < 1:
                            ts.add(float(t))
        ts = sorted(ts)
        probe = [ts[0]]
        for a, b in zip(ts, ts[1:]):
            probe += [(a + b) / 2, b]
        letters = self.labels(p[None] + np.asarray(probe)[:, None] * d[None])
        return collapse(letters)


def collapse(seq) -> tuple:
    out = []
    for a in seq:
        if not out or out[-1] != a:
            out.append(a)
    return tuple(out)


# ------------------------------------------------------------------------------ Spot
def bdd_of(letter, atoms, aut):
    """The BDD of the letter projected on ``atoms`` (every atom assigned)."""
    f = " & ".join(a if a in letter else f"!{a}" for a in atoms) if atoms else "1"
    return spot.formula_to_bdd(spot.formula(f), aut.get_dict(), aut)


def spot_word_holds(spec: str, prefix, loop, atoms) -> bool:
    """Whether Spot's automaton of ``spec`` accepts ``prefix (loop)^ω`` (letters: sets of atoms)."""
    def letter(a):
        return " & ".join(p if p in a else f"!{p}" for p in atoms) if atoms else "1"
    cyc = "cycle{" + "; ".join(letter(a) for a in loop) + "}"
    w = spot.parse_word(("; ".join(letter(a) for a in prefix) + "; " if prefix else "") + cyc)
    return spot.translate(spot.formula(spec)).intersects(w.as_automaton())


class TS:
    """A transition system as a Spot automaton: every edge labelled by the letter it enters."""

    def __init__(self, aut, atoms):
        self.aut, self.atoms = aut, atoms
        self.ts = spot.make_twa_graph(aut.get_dict())
        for a in atoms:
            self.ts.register_ap(a)
        self.ts.set_acceptance(0, spot.acc_code.t())
        self.ts.new_states(1)
        self.ts.set_init_state(0)
        self.names = {}
        self._bdd = {}

    def state(self, key) -> int:
        if key not in self.names:
            self.names[key] = self.ts.new_state()
        return self.names[key]

    def edge(self, src, dst, letter):
        if letter not in self._bdd:
            self._bdd[letter] = bdd_of(letter, self.atoms, self.ts)
        self.ts.new_edge(self.state(src) if src != 0 else 0, self.state(dst), self._bdd[letter])

    def chain(self, src, letters, dst, tag):
        """``src`` -> ... -> ``dst`` reading ``letters`` (the last one entering ``dst``)."""
        prev = src
        for k, a in enumerate(letters[:-1]):
            mid = ("mid", tag, k)
            self.edge(prev, mid, a)
            prev = mid
        self.edge(prev, dst, letters[-1])

    def nonempty(self) -> bool:
        return bool(self.ts.intersects(self.aut))


# ------------------------------------------------------------------------------ the grid-product oracle
def conservative(task, margin: str) -> bool:
    """Whether a robust centre polyline with ``rho_min + margin`` clearance satisfies the spec (Spot)."""
    occ, s, rho, spec = task["occ"], task["s"], task["rho_min"], task["spec"]
    atoms = sorted(str(a) for a in spot.atomic_prop_collect(spot.formula(spec)))
    lab = Labeller(task["regions"], atoms, occ, s, rho)
    need = rho + {"sure": s * math.sqrt(2), "tight": s * math.sqrt(2) / 2 + 0.1 * s, "edge": s / 2}[margin]
    nx, ny = occ.shape
    c = centres(occ.shape, s).reshape(nx, ny, 2)
    clear = (clearance(occ, s, c.reshape(-1, 2)).reshape(nx, ny) >= need) & ~occ
    e = EPS * s
    # vertices whose label is robust (the same at the centre and 8 points EPS around it)
    ok = np.zeros_like(clear)
    letter = {}
    for i, j in np.argwhere(clear):
        around = [c[i, j] + (dx * e, dy * e) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
        ls = lab.labels(around)
        if len(set(ls)) == 1:
            ok[i, j] = True
            letter[(i, j)] = ls[0]
    aut = spot.translate(spot.formula(spec))
    ts = TS(aut, atoms)
    # zones: same-letter cells joined by robust one-letter segments; other robust segments: chains
    parent = {k: k for k in letter}

    def find(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    moves = []
    for (i, j) in letter:
        for di, dj in ((1, 0), (0, 1), (-1, 0), (0, -1)):
            n = (i + di, j + dj)
            if n not in letter:
                continue
            w = robust_word(lab, c[i, j], c[n], e)
            if w is None:
                continue
            if len(w) == 1:
                parent[find((i, j))] = find(n)
            else:
                moves.append(((i, j), n, w))
    zone = {k: find(k) for k in letter}
    for a, b, w in moves:
        za, zb = zone[a], zone[b]
        ts.chain(("z", za), list(w[1:]), ("z", zb), (za, zb, w))
        ts.chain(("z", za), list(w[1:]), ("s", zb), (za, zb, w))
    for z in set(zone.values()):  # staying for ever in a zone: the word ends with its letter repeated
        ts.edge(("s", z), ("s", z), letter[z])
    # the start: straight segments to centres within 3 cells, clear and robust
    p = np.asarray(task["start"], float)
    i0, j0 = int(p[0] // s), int(p[1] // s)
    linked = False
    for (i, j) in letter:
        if abs(i - i0) > 3 or abs(j - j0) > 3:
            continue
        if segment_clearance(occ, s, p, c[i, j]) < rho - 1e-9:
            continue
        w = robust_word(lab, p, c[i, j], e, fixed_start=True)
        if w is None:
            continue
        z = zone[(i, j)]
        for kind in ("z", "s"):
            ts.chain(0, list(w), (kind, z), ("start", i, j, kind))
        linked = True
    return linked and ts.nonempty()


def robust_word(lab, p, q, e, fixed_start=False):
    """The segment's exact word if the segment shifted by ``e`` either side (and along) gives the same."""
    w = lab.segment_word(p, q)
    d = np.asarray(q, float) - np.asarray(p, float)
    n = np.array([-d[1], d[0]]) / (np.hypot(*d) or 1.0)
    for sh in (n * e, -n * e):
        p2 = p if fixed_start else p + sh
        if lab.segment_word(p2, q + sh) != w:
            return None
    return w


def permissive(task) -> bool | None:
    """An over-approximation (X-free specs): False proves the task unsatisfiable; None for X specs."""
    spec = task["spec"]
    f = spot.formula(spec)
    if not f.is_syntactic_stutter_invariant():
        return None
    occ, s, rho = task["occ"], task["s"], task["rho_min"]
    atoms = sorted(str(a) for a in spot.atomic_prop_collect(f))
    lab = Labeller(task["regions"], atoms, occ, s, rho)
    nx, ny = occ.shape
    c = centres(occ.shape, s).reshape(nx, ny, 2)
    cl = clearance(occ, s, c.reshape(-1, 2)).reshape(nx, ny)
    usable = (cl + s * math.sqrt(2) / 2 >= rho - 1e-9) & ~occ
    letters = {}
    xs_all = sorted({v for b in lab.boxes.values() for v in (b[0], b[1])})
    ys_all = sorted({v for b in lab.boxes.values() for v in (b[2], b[3])})
    for i, j in np.argwhere(usable):
        x0, x1, y0, y1 = i * s, (i + 1) * s, j * s, (j + 1) * s
        xs = sorted({x0, x1} | {v for v in xs_all if x0 < v < x1})
        ys = sorted({y0, y1} | {v for v in ys_all if y0 < v < y1})
        px = xs + [(a + b) / 2 for a, b in zip(xs, xs[1:])]
        py = ys + [(a + b) / 2 for a, b in zip(ys, ys[1:])]
        pts = [(x, y) for x in px for y in py]
        # a valid motion keeps rho_min: obstacle never holds on it
        letters[(i, j)] = {a - {"obstacle"} for a in lab.labels(pts)}
    aut = spot.translate(f)
    ts = TS(aut, atoms)
    for (i, j), ls in letters.items():
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                n = (i + di, j + dj)
                for a in ls:
                    for b in letters.get(n, ()):
                        ts.edge((i, j, a), (n[0], n[1], b), b)
    p = np.asarray(task["start"], float)
    a0 = lab.labels(p[None])[0] - {"obstacle"}
    i0, j0 = min(int(p[0] // s), nx - 1), min(int(p[1] // s), ny - 1)
    for di in (-1, 0):  # the start may lie on a cell's edge
        for dj in (-1, 0):
            k = (i0 + di, j0 + dj) if (di == 0 or p[0] == i0 * s) and (dj == 0 or p[1] == j0 * s) else None
            if k in letters and a0 in letters[k]:
                ts.edge(0, (k[0], k[1], a0), a0)
    return ts.nonempty()


def grid_product_oracle(task) -> str:
    """``sure`` / ``tight`` / ``edge`` (satisfiable: a polyline through cell centres whose every cell has
    the cell's diagonal / half of it plus a tenth of a cell / nothing of clearance beyond ``rho_min``),
    ``unsat`` (surely not), ``unclear``."""
    if conservative(task, "sure"):
        return "sure"
    if conservative(task, "tight"):
        return "tight"
    if conservative(task, "edge"):
        return "edge"
    if permissive(task) is False:
        return "unsat"
    return "unclear"


# ------------------------------------------------------------------------------ the exit-0 re-check
def recheck_exit0(task, res: dict) -> list:
    """Problems of an exit-0 JSON result (empty: the oracles agree it satisfies the task)."""
    problems = []
    if res.get("spec_satisfied") is not True:
        problems.append("spec_satisfied is not true")
    tr = res.get("trajectory")
    if not tr:
        return problems + ["no trajectory"]
    x, y, vx, vy, ax, ay = (np.asarray(tr[k], float) for k in ("x", "y", "vx", "vy", "ax", "ay"))
    t = np.asarray(tr["t"], float)
    H = len(x) - 1
    if H == 0:
        pts, step = np.array([[x[0], y[0]]]), np.zeros(1, int)
    else:
        dt = float(t[1] - t[0])
        tau = np.linspace(0.0, dt, DENSE, endpoint=False)[None, :]
        px = x[:-1, None] + vx[:-1, None] * tau + 0.5 * ax[:H, None] * tau ** 2
        py = y[:-1, None] + vy[:-1, None] * tau + 0.5 * ay[:H, None] * tau ** 2
        pts = np.vstack([np.stack([px.ravel(), py.ravel()], 1), [[x[-1], y[-1]]]])
        step = np.concatenate([np.repeat(np.arange(H), DENSE), [H]])
    if np.hypot(pts[0, 0] - task["start"][0], pts[0, 1] - task["start"][1]) > 1e-6:
        problems.append(f"the trajectory starts at {pts[0]}, not at the start {task['start']}")
    d = clearance(task["occ"], task["s"], pts)
    if d.min() < task["rho_min"] - 1e-6:
        k = int(d.argmin())
        problems.append(f"clearance {d.min():.4f} m < rho_min {task['rho_min']} at ({pts[k, 0]:.3f}, {pts[k, 1]:.3f})")
    spec = task["spec"]
    atoms = sorted(str(a) for a in spot.atomic_prop_collect(spot.formula(spec)))
    lab = Labeller(task["regions"], atoms, task["occ"], task["s"], task["rho_min"])
    letters = lab.labels(pts)
    m = res.get("tracked_loop_start")
    if m is None:
        seq = collapse(letters)
        prefix, loop = seq[:-1], seq[-1:]
    else:
        m = int(m)
        if H and (abs(x[m] - x[H]) > 1e-6 or abs(y[m] - y[H]) > 1e-6 or abs(vx[m] - vx[H]) > 1e-6
                  or abs(vy[m] - vy[H]) > 1e-6):
            problems.append(f"the loop does not close: sample {m} != sample {H}")
        pre, cyc = collapse(letters[: int(np.searchsorted(step, m))]), collapse(letters[int(np.searchsorted(step, m)):-1])
        cyc = cyc or (letters[-1],)
        if len(cyc) > 1 and cyc[0] == cyc[-1]:
            cyc = cyc[:-1]
        if pre and pre[-1] == cyc[0]:
            pre = pre[:-1]
        prefix, loop = pre, cyc
    if not spot_word_holds(spec, prefix, loop, atoms):
        show = lambda w: "; ".join("{" + ",".join(sorted(a)) + "}" for a in w)  # noqa: E731
        problems.append(f"Spot: {spec!r} fails on the resampled word {show(prefix)} ({show(loop)})^w")
    return problems


# ------------------------------------------------------------------------------ tasks
def random_box(rng, occ, s, free_cells):
    """A box at random real coordinates near a free cell: tiny, one cell, small or large."""
    nx, ny = occ.shape
    i, j = free_cells[int(rng.integers(len(free_cells)))]
    size = rng.choice(["tiny", "cell", "small", "large", "aligned"], p=[0.02, 0.17, 0.39, 0.27, 0.15])
    if size == "cell":
        return [i * s, (i + 1) * s, j * s, (j + 1) * s]
    if size == "aligned":
        w, h = (int(v) for v in rng.integers(1, 4, 2))
        return [i * s, min(nx, i + w) * s, j * s, min(ny, j + h) * s]
    lo, hi = {"tiny": (0.05, 0.4), "small": (1.0, 2.5), "large": (2.5, 6.0)}[size]
    w, h = rng.uniform(lo, hi, 2) * s
    cx, cy = (i + rng.random()) * s, (j + rng.random()) * s
    x0, y0 = max(0.0, cx - w / 2), max(0.0, cy - h / 2)
    return [round(x0, 4), round(min(nx * s, x0 + w), 4), round(y0, 4), round(min(ny * s, y0 + h), 4)]


def make_task(rng, map_kind: str | None = None, template: str | None = None) -> dict:
    """One random task: the scenario TOML's content, its map and what the oracles need."""
    map_kind = map_kind or str(rng.choice(MAP_KINDS))
    template = template or str(rng.choice(sorted(TEMPLATES)))
    while True:
        occ = random_map(rng, map_kind)
        s = float(rng.choice([1.0, 1.0, 0.5]))
        rho = round(float(rng.choice([0.1, 0.2, 0.3, 0.5])) * (s if rng.random() < 0.5 else 1.0), 4)
        inflate = float(rng.choice([0.0, rho, round(rho / 2, 4)]))
        infl = inflated_walls(occ, s, inflate)
        cl = clearance(occ, s, centres(occ.shape, s)).reshape(occ.shape)
        free = [tuple(k) for k in np.argwhere(~infl & (cl >= rho))]
        if len(free) >= 12:
            break
    regions = {}
    for n in ("a", "b", "c", "d")[: int(rng.integers(3, 5))]:
        r = rng.random()
        if regions and r < 0.15:  # nested in an earlier box
            b = regions[str(rng.choice(sorted(regions)))]
            fx, fy = sorted(rng.uniform(0, 1, 2)), sorted(rng.uniform(0, 1, 2))
            regions[n] = [round(b[0] + fx[0] * (b[1] - b[0]), 4), round(b[0] + fx[1] * (b[1] - b[0]), 4),
                          round(b[2] + fy[0] * (b[3] - b[2]), 4), round(b[2] + fy[1] * (b[3] - b[2]), 4)]
            if regions[n][1] - regions[n][0] < s or regions[n][3] - regions[n][2] < s:  # thin: tiny boxes are random_box's
                regions[n] = random_box(rng, occ, s, free)
        elif regions and r < 0.3:  # overlapping an earlier box
            b = regions[str(rng.choice(sorted(regions)))]
            dx, dy = rng.uniform(-0.6, 0.6, 2) * (b[1] - b[0], b[3] - b[2])
            nx_, ny_ = occ.shape[0] * s, occ.shape[1] * s
            regions[n] = [round(max(0.0, b[0] + dx), 4), round(min(nx_, b[1] + dx), 4),
                          round(max(0.0, b[2] + dy), 4), round(min(ny_, b[3] + dy), 4)]
            if regions[n][1] - regions[n][0] < s or regions[n][3] - regions[n][2] < s:  # thin: tiny boxes are random_box's
                regions[n] = random_box(rng, occ, s, free)
        else:
            regions[n] = random_box(rng, occ, s, free)
    nxy = occ.shape
    for n, b in list(regions.items()):  # tlnav refuses a box whose cell centres are all walls: redraw those
        for _ in range(20):
            inside = [(i, j) for i in range(nxy[0]) for j in range(nxy[1])
                      if b[0] <= (i + 0.5) * s <= b[1] and b[2] <= (j + 0.5) * s <= b[3]]
            if not inside or any(not infl[k] for k in inside):  # no centre at all: a tiny box, kept
                break
            b = regions[n] = random_box(rng, occ, s, free)
    start = start_point(rng, occ, s, rho, infl, free)
    if template == "until" and rng.random() < 0.7:  # a U b: start in a (else it holds only if b holds at once)
        x0, x1, y0, y1 = regions["a"]
        for _ in range(50):
            p = (round(float(rng.uniform(x0, x1)), 6), round(float(rng.uniform(y0, y1)), 6))
            i, j = min(int(p[0] // s), occ.shape[0] - 1), min(int(p[1] // s), occ.shape[1] - 1)
            if not infl[i, j] and clearance(occ, s, [p])[0] >= rho:
                start = p
                break
    spec = str(rng.choice(TEMPLATES[template]))
    if rng.random() < 0.5:
        spec = f"({spec}) & G !obstacle"
    ctrl = {"dt": float(rng.choice([0.5, 1.0])), "u_max": round(float(rng.uniform(0.5, 2.0)), 3),
            "v_max": round(float(rng.uniform(1.0, 3.0)), 3), "rho_min": rho,
            "q1": round(float(rng.uniform(1.0, 10.0)), 3), "q2": round(float(rng.uniform(0.1, 1.0)), 3)}
    doc = {"name": f"fuzz {map_kind} {template}",
           "map": {"grid": "map.txt", "cell_size": s, "inflate": inflate},
           "start": {"position": list(start)}, "regions": regions, "spec": {"ltl": spec}, "controller": ctrl}
    return {"doc": doc, "map_text": text_map(occ), "occ": occ, "s": s, "rho_min": rho, "infl": infl,
            "regions": regions, "start": start, "spec": spec, "map_kind": map_kind, "template": template}


def start_point(rng, occ, s, rho, infl, free):
    """A free start >= rho_min from the walls; a third of them exactly rho_min from a wall or the edge."""
    nx, ny = occ.shape
    if rng.random() < 0.35:
        cands = []
        for i, j in free:
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if not (0 <= a < nx and 0 <= b < ny) or occ[a, b]:
                    cands.append((i, j, di, dj))
        for _ in range(20):
            if not cands:
                break
            i, j, di, dj = cands[int(rng.integers(len(cands)))]
            along = (rng.uniform(0.3, 0.7)) * s
            if di:
                x = (i + 1) * s - rho if di > 0 else i * s + rho
                p = (x, j * s + along)
            else:
                y = (j + 1) * s - rho if dj > 0 else j * s + rho
                p = (i * s + along, y)
            p = (round(p[0], 6), round(p[1], 6))
            if abs(clearance(occ, s, [p])[0] - rho) < 1e-9 and not infl[int(p[0] // s), int(p[1] // s)]:
                return p
    i, j = free[int(rng.integers(len(free)))]
    return (round((i + 0.5) * s, 6), round((j + 0.5) * s, 6))


def task_from_folder(folder: Path) -> dict:
    """A saved case (``scen.toml`` and its text map) read back for the oracles (re-running a failure)."""
    import tomllib

    doc = tomllib.loads((Path(folder) / "scen.toml").read_text())
    occ = read_text_map((Path(folder) / doc["map"]["grid"]).read_text())
    s, inflate = float(doc["map"]["cell_size"]), float(doc["map"].get("inflate", 0.0))
    name = doc["name"].split()
    return {"doc": doc, "occ": occ, "s": s, "rho_min": float(doc["controller"]["rho_min"]),
            "infl": inflated_walls(occ, s, inflate), "regions": {k: list(map(float, v)) for k, v in doc["regions"].items()},
            "start": tuple(map(float, doc["start"]["position"])), "spec": doc["spec"]["ltl"],
            "map_kind": name[1] if len(name) > 2 else "?", "template": name[2] if len(name) > 2 else "?"}


def to_toml(doc: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(float(v))
        if isinstance(v, str):
            return json.dumps(v)
        return "[" + ", ".join(val(x) for x in v) + "]"
    lines = [f"{k} = {val(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {val(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ running
def _limit_memory():  # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    os.nice(5)


_WORKER = r"""
import contextlib, io, os, sys, traceback
proto = os.fdopen(os.dup(1), "w")  # the answers; fd 1 itself (C libraries' prints) goes to /dev/null
os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
from tlnav_lib.apps.cli import main
for line in sys.stdin:
    folder = line.strip()
    os.chdir(folder)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(["plan", "scen.toml", "--out", "r.json"])
        except SystemExit as e:
            code = e.code
        except BaseException:
            err.write(traceback.format_exc())
            code = "traceback"
    with open("stderr.txt", "w") as f:
        f.write(err.getvalue())
    print(code, file=proto, flush=True)
"""


class Worker:
    """One ``python`` child (``nice``, 4 GB address space) that imports tlnav once and runs
    ``tlnav_lib.apps.cli.main(["plan", "scen.toml", "--out", "r.json"])`` in each folder it is sent;
    a task that takes longer than ``timeout`` seconds kills the child (a new one serves the next)."""

    def __init__(self, timeout: float = 60.0):
        self.timeout, self.proc = timeout, None

    def _start(self):
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.log = tempfile.TemporaryFile("w+")  # the child's own stderr (C libraries, a crash)
        self.proc = subprocess.Popen([sys.executable, "-c", _WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.log, text=True, env=env, preexec_fn=_limit_memory)

    def run(self, folder: Path):
        import select

        if self.proc is None or self.proc.poll() is not None:
            self._start()
        t0 = time.perf_counter()
        self.proc.stdin.write(f"{folder}\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], self.timeout)
        line = self.proc.stdout.readline() if ready else None
        secs = time.perf_counter() - t0
        err_file = Path(folder) / "stderr.txt"
        if not line:  # no answer in time, or the child died (memory limit, a crash)
            self.log.seek(0)
            tail = self.log.read()[-2000:]
            self.close()
            died = f"the worker died: {tail}" if ready else f"no answer within {self.timeout:.0f} s"
            return ("timeout" if not ready else "crash"), died, secs
        code = line.strip()
        err = err_file.read_text() if err_file.exists() else ""
        return (int(code) if code.lstrip("-").isdigit() else code), err, secs

    def close(self):
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


def run_tlnav(folder: Path, mode: str = "worker", timeout: float = 60.0, worker: Worker | None = None):
    """(exit status, 'timeout' or 'traceback'; stderr; seconds) of ``tlnav plan scen.toml --out r.json``
    in ``folder``: ``mode`` ``subprocess`` (``python -m tlnav_lib``, a fresh process, 60 s, 4 GB),
    ``worker`` (:class:`Worker`) or ``inprocess`` (no time or memory limit: the test's fast mode)."""
    t0 = time.perf_counter()
    if mode == "worker":
        return worker.run(folder)
    if mode == "inprocess":
        from tlnav_lib.apps.cli import main

        err = io.StringIO()
        cwd = os.getcwd()
        try:
            os.chdir(folder)
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code = main(["plan", "scen.toml", "--out", "r.json"])
                except SystemExit as e:
                    code = e.code
                except BaseException:  # a traceback is a finding
                    import traceback

                    err.write(traceback.format_exc())
                    code = "traceback"
        finally:
            os.chdir(cwd)
        return code, err.getvalue(), time.perf_counter() - t0
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    try:
        cp = subprocess.run([sys.executable, "-m", "tlnav_lib", "plan", "scen.toml", "--out", "r.json"], cwd=folder,
                            capture_output=True, text=True, timeout=timeout, env=env, preexec_fn=_limit_memory)
        return cp.returncode, cp.stderr, time.perf_counter() - t0
    except subprocess.TimeoutExpired:
        return "timeout", f"no answer within {timeout:.0f} s", timeout


def classify(task, code, err: str, folder: Path) -> tuple[str, str]:
    """The outcome class and a one-line reason."""
    if code in ("timeout", "crash"):
        return "timeout", err or "the process died (memory limit or a crash)"
    if "Traceback" in err or code not in (0, 1, 2, 3):
        return ("timeout" if "MemoryError" in err else "traceback"), err.strip().splitlines()[-1] if err.strip() else str(code)
    if code == 3:
        return "exit3", err.strip()[-300:]
    if code == 2:  # tlnav's rules: a region must contain a cell centre, and one outside the walls
        rule = "contains no cell centre" in err or "lies entirely inside walls" in err
        return ("rejected_by_rule" if rule else "exit2"), err.strip()[-300:]
    if code == 0:
        problems = recheck_exit0(task, json.loads((folder / "r.json").read_text()))
        if not problems and permissive(task) is False:  # the oracles cross-checked on tlnav's successes
            return "oracle_disagrees", "exit 0 re-checked, but the permissive grid product is empty"
        return ("wrong0", "; ".join(problems)) if problems else ("ok", "")
    verdict = grid_product_oracle(task)
    reason = err.strip().splitlines()[-1][:200] if err.strip() else ""
    if verdict in ("sure", "tight", "edge") and permissive(task) is False:  # a proof each way: one oracle is wrong
        return "oracle_disagrees", f"conservative {verdict} but the permissive grid product is empty; {reason}"
    return {"sure": "refused_false", "tight": "refused_false_tight", "edge": "refused_false_edge", "unsat": "refused_true",
            "unclear": "refused_unclear"}[verdict], reason


def write_case(task, folder: Path):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scen.toml").write_text(to_toml(task["doc"]))
    (folder / "map.txt").write_text(task["map_text"])
    (folder / "cmd.sh").write_text("ulimit -v 4000000; timeout 60 tlnav plan scen.toml --out r.json; echo exit $?\n")


def campaign(n: int, seed: int, out: Path | None = None, mode: str = "worker", map_kinds=MAP_KINDS,
             templates=None, verbose: bool = False, log=print, keep=()) -> list[dict]:
    """Run ``n`` tasks; returns one record per task (class, kinds, reason, seconds, exit status)."""
    rng = np.random.default_rng(seed)
    templates = sorted(templates or TEMPLATES)
    records = []
    worker = Worker() if mode == "worker" else None
    with tempfile.TemporaryDirectory(prefix="fuzz-campaign-") as tmp, contextlib.ExitStack() as stack:
        if worker is not None:
            stack.callback(worker.close)
        for k in range(n):
            task = make_task(rng, str(map_kinds[k % len(map_kinds)]), str(templates[int(rng.integers(len(templates)))]))
            folder = Path(tmp) / f"case{k:04d}"
            write_case(task, folder)
            code, err, secs = run_tlnav(folder, mode, worker=worker)
            try:
                cls, why = classify(task, code, err, folder)
            except Exception as e:  # an oracle failure: report it, never hide it as a tlnav outcome
                cls, why = "oracle_error", f"{type(e).__name__}: {e}"
            rec = {"case": k, "class": cls, "map_kind": task["map_kind"], "template": task["template"],
                   "spec": task["spec"], "exit": code, "seconds": round(secs, 2), "why": why}
            records.append(rec)
            if verbose:
                log(f"{k:4d} {cls:22s} {secs:6.1f}s {task['map_kind']:9s} {task['spec']:40s} {why[:120]}")
            if out is not None and cls in FAILURES + ("oracle_error",) + tuple(keep):
                dst = out / f"{cls}_{k:04d}_{task['map_kind']}_{task['template']}"
                shutil.copytree(folder, dst, dirs_exist_ok=True)
                (dst / "stderr.txt").write_text(err)
                (dst / "why.txt").write_text(f"{cls}: {why}\nexit {code}, {secs:.1f} s\nspec {task['spec']}\n")
    return records


def rerun(folder: Path, mode: str = "worker") -> list[dict]:
    """Every saved case under ``folder`` (``<class>_<case>_<map kind>_<template>/``) planned and judged again."""
    records = []
    worker = Worker() if mode == "worker" else None
    try:
        for case in sorted(p for p in Path(folder).iterdir() if (p / "scen.toml").is_file()):
            task = task_from_folder(case)
            import re

            m = re.match(r"^(.*)_(\d+)_([a-z]+)_(.*)$", case.name)
            before, mk, tp = (m.group(1), m.group(3), m.group(4)) if m else ("?", "?", "?")
            with tempfile.TemporaryDirectory() as tmp:
                shutil.copy(case / "scen.toml", tmp)
                shutil.copy(case / task["doc"]["map"]["grid"], tmp)
                code, err, secs = run_tlnav(Path(tmp), mode, worker=worker)
                cls, why = classify(task, code, err, Path(tmp))
            records.append({"case": case.name, "class": cls, "before": before, "map_kind": mk, "template": tp,
                            "spec": task["spec"], "exit": code, "seconds": round(secs, 2), "why": why})
    finally:
        if worker is not None:
            worker.close()
    return records


def summary(records) -> str:
    cls = [c for c in CLASSES if any(r["class"] == c for r in records)] + \
        sorted({r["class"] for r in records} - set(CLASSES))
    lines = []
    for key in ("template", "map_kind"):
        tab = defaultdict(Counter)
        for r in records:
            tab[r[key]][r["class"]] += 1
        head = f"{key:12s} " + " ".join(f"{c:>{max(len(c), 4)}s}" for c in cls) + "      n"
        lines += [head, "-" * len(head)]
        for k in sorted(tab):
            lines.append(f"{k:12s} " + " ".join(f"{tab[k][c]:{max(len(c), 4)}d}" for c in cls)
                         + f" {sum(tab[k].values()):6d}")
        tot = Counter(r["class"] for r in records)
        lines += [f"{'total':12s} " + " ".join(f"{tot[c]:{max(len(c), 4)}d}" for c in cls) + f" {len(records):6d}", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="number of tasks (default 100)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="folder for every failing case's files")
    ap.add_argument("--mode", choices=("worker", "subprocess", "inprocess"), default="worker",
                    help="worker (default): one child process (60 s per task, 4 GB) that imports tlnav once; "
                         "subprocess: python -m tlnav_lib per task; inprocess: no time or memory limit")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--keep", default="refused_false_tight,refused_false_edge",
                    help="comma-separated classes also written to --out (default: the other false refusals)")
    ap.add_argument("--json", type=Path, default=None, help="write every record here")
    ap.add_argument("--rerun", type=Path, default=None,
                    help="plan and judge again every case saved under this folder by an earlier run (after a fix)")
    args = ap.parse_args(argv)
    if args.rerun is not None:
        records = rerun(args.rerun, args.mode)
        moves = Counter((r["before"], r["class"]) for r in records)
        print(f"{len(records)} saved cases planned again (class before -> now):")
        for (b, a), k in sorted(moves.items()):
            print(f"  {b:22s} -> {a:22s} {k:5d}")
        still = [r for r in records if r["class"] in FAILURES + ("oracle_error",)]
        return 1 if still else 0
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    records = campaign(args.n, args.seed, args.out, args.mode, verbose=args.verbose,
                       keep=[c for c in args.keep.split(",") if c])
    print(f"\n{args.n} tasks, seed {args.seed}, {time.perf_counter() - t0:.0f} s\n")
    print(summary(records))
    bad = [r for r in records if r["class"] in FAILURES + ("oracle_error",)]
    for r in bad[:40]:
        print(f"  {r['class']:14s} case {r['case']:4d} {r['map_kind']:9s} {r['spec']!r}: {r['why'][:150]}")
    if args.json is not None:
        args.json.write_text(json.dumps(records, indent=1, default=str))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
