"""Fuzz ``tlnav plan`` for spec correctness: random maps and the real maps, random regions and specs.

Run: ``python benchmarks/fuzz_spec_correctness.py [--n 200] [--seed 0] [--subprocess 3]``

Every case is a scenario TOML written to a temporary folder and planned through the real command
line, in process (``tlnav_lib.apps.cli.main(["plan", ...])``); the first ``--subprocess`` cases are also
run as ``python -m tlnav_lib plan`` to check that the console script gives the same exit status.
Maps: random 12..20 x 12..20 grids with wall blocks (inflation 0 or 0.5 m), and the paper's maps
(``data/scenarios/simple.toml``, ``complex.toml``; the MovingAI maps under ``data/maps/movingai/``
when that folder exists) with random regions near a random start. Specs: X-free templates
(any order, ordered, avoid, until, revisit, patrol), sometimes with ``& G !obstacle``.

For every exit-0 result the JSON is checked by oracles outside tlnav: Spot decides the spec on the
reported label word (``verdict.word``); brute force over the wall cells checks the clearance of
every sample and of 20 points per zero-order-hold step (the map's edge too); for ``G !b`` no such point is inside b.

Printed: how many cases exit 0, 1, 2, 3, how many exit-0 results violate the spec (per Spot) or
the clearance / avoidance checks, the exit-1 reasons, the slowest case and the total time.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import spot

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tlnav_lib.apps.cli import main  # noqa: E402
from tlnav_lib.io.scenario_toml import load_scenario  # noqa: E402

TEMPLATES = {
    "any_order": "F {a} & F {b}",
    "ordered": "F({a} & F {b})",
    "avoid": "F {a} & G !{b}",
    "until": "!{b} U {a}",
    "revisit": "F({a} & F({b} & F {a}))",
    "patrol": "G F {a} & G F {b}",
}
DENSE = 20


# ------------------------------------------------------------------------------ TOML
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float, np.integer, np.floating)):
        return repr(float(v)) if isinstance(v, (float, np.floating)) else str(int(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    """A flat TOML writer: top-level scalars, then one table per dict (enough for scenario files)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ cases
def pick_spec(rng, names):
    kind = str(rng.choice(sorted(TEMPLATES)))
    a, b = (str(x) for x in rng.permutation(names)[:2])
    spec = TEMPLATES[kind].format(a=a, b=b)
    if rng.random() < 0.5:
        spec = f"({spec}) & G !obstacle"
    return spec, kind, (a, b)


def random_regions(rng, occ, window, sizes):
    """2-4 cell-aligned boxes inside ``window`` = (i0, i1, j0, j1), each with a lower-left cell free in ``occ``.

    ``occ`` is the *inflated* map: a region entirely inside inflated walls is a bad scenario (exit 2).
    """
    i0, i1, j0, j1 = window
    free = [(i, j) for i, j in np.argwhere(~occ) if i0 <= i < i1 and j0 <= j < j1]
    regions = {}
    for r in range(int(rng.integers(2, 5))):
        i, j = free[int(rng.integers(len(free)))]
        w, h = (int(x) for x in rng.integers(sizes[0], sizes[1] + 1, 2))
        regions[f"g{r + 1}"] = [float(i), float(min(i + w, occ.shape[0])), float(j), float(min(j + h, occ.shape[1]))]
    return regions


def outside_regions(i, j, regions):
    return not any(b[0] <= i + 0.5 <= b[1] and b[2] <= j + 0.5 <= b[3] for b in regions.values())


def random_map_case(rng, folder: Path, tight: bool = False):
    """A random grid case; ``tight``: inflation 0.5 m below rho_min (0.8..1.2 m), where the planner's
    cells come closer to the walls than the MILP may (the label changes must then move)."""
    nx, ny = (int(x) for x in rng.integers(12, 21, 2))
    occ = np.zeros((nx, ny), bool)
    for _ in range(int(rng.integers(0, 7))):
        i, j = rng.integers(0, nx), rng.integers(0, ny)
        w, h = rng.integers(1, 5, 2)
        occ[i:i + w, j:j + h] = True
    inflate = 0.5 if tight else float(rng.choice([0.0, 0.5]))
    inflated = load_grid(occ).inflate(inflate).occupied
    if (~inflated).sum() < 10:
        occ[:] = False
        inflated = occ
    regions = random_regions(rng, inflated, (0, nx, 0, ny), (1, 3))
    # tight: rho_min first, and a start rho_min from the walls (else the case is refused at once)
    rho_min = float(rng.choice([0.8, 1.0, 1.2])) if tight else None
    room = load_grid(occ).inflate(rho_min + 0.01).occupied if tight else inflated
    starts = [(i, j) for i, j in np.argwhere(~inflated & ~room) if outside_regions(i, j, regions)]
    if not starts:
        return None
    i, j = starts[int(rng.integers(len(starts)))]
    rows = ["".join("#" if occ[x, y] else "." for x in range(nx)) for y in range(ny - 1, -1, -1)]
    (folder / "map.txt").write_text("\n".join(rows) + "\n")
    spec, kind, ab = pick_spec(rng, sorted(regions))
    doc = {"name": "fuzz", "map": {"grid": "map.txt", "cell_size": 1.0, "inflate": inflate},
           "start": {"position": [float(i) + 0.5, float(j) + 0.5]}, "regions": regions, "spec": {"ltl": spec},
           "controller": {"rho_min": rho_min if tight else float(rng.choice([0.1, 0.2, 0.3])),
                          "dt": float(rng.choice([1.0, 1.0, 0.5]))}}
    return doc, kind, ab, f"random {nx}x{ny} inflate {inflate}"


def load_grid(occ):
    from tlnav_lib.world.maps import GridMap

    return GridMap(occ, 1.0)


_REAL_CACHE: dict = {}


def real_map_case(rng, path: Path, folder: Path):
    """The scenario file's map and controller, with a random start and random regions near it."""
    if path not in _REAL_CACHE:
        if path.suffix == ".map":  # a MovingAI map: a scenario around it (inflation 0.5 m, rho_min 0.3 m)
            from tlnav_lib.world.maps import load_movingai_map

            gm = load_movingai_map(path)
            doc = {"name": path.stem, "map": {"movingai": str(path.resolve()), "cell_size": 1.0, "inflate": 0.5},
                   "controller": {"rho_min": 0.3}}
            _REAL_CACHE[path] = (doc, gm.occupied, gm.inflate(0.5).occupied)
        else:
            doc = tomllib.loads(path.read_text())
            for key in ("image", "grid", "movingai"):
                if key in doc["map"]:
                    doc["map"][key] = str((path.parent / doc["map"][key]).resolve())
            sc = load_scenario(path)
            _REAL_CACHE[path] = (doc, sc.grid_map.occupied, sc.inflated_map.occupied)
    base, occ, inflated = _REAL_CACHE[path]
    rho_min = float(rng.choice([0.3, 0.5, 1.0]))
    key = (path, rho_min)
    if key not in _REAL_CACHE:  # starts at least rho_min from the walls (and free after inflation)
        _REAL_CACHE[key] = np.argwhere(~inflated & ~load_grid(occ).inflate(rho_min + 0.01).occupied)
    free = _REAL_CACHE[key]
    i, j = free[int(rng.integers(len(free)))]
    r = 15  # regions within 15 cells of the start: moderate MILP horizons
    window = (max(0, i - r), i + r + 1, max(0, j - r), j + r + 1)
    regions = random_regions(rng, inflated, window, (2, 4))
    if not outside_regions(i, j, regions):
        return None
    spec, kind, ab = pick_spec(rng, sorted(regions))
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    doc["start"] = {"position": [float(i) + 0.5, float(j) + 0.5]}
    doc["regions"] = regions
    doc["spec"] = {"ltl": spec}
    doc["controller"] = dict(base.get("controller", {}), rho_min=rho_min)
    return doc, kind, ab, f"{path.stem} start ({i + 0.5}, {j + 0.5})"


# ------------------------------------------------------------------------------ oracles
def spot_word(word_json, atoms):
    def letter(a):
        return " & ".join(p if p in a else f"!{p}" for p in atoms) if atoms else "1"

    cycle = "cycle{" + "; ".join(letter(set(a)) for a in word_json["loop"]) + "}"
    if word_json["prefix"]:
        return spot.parse_word("; ".join(letter(set(a)) for a in word_json["prefix"]) + "; " + cycle)
    return spot.parse_word(cycle)


def spot_holds(spec, word_json):
    f = spot.formula(spec)
    atoms = {str(a) for a in spot.atomic_prop_collect(f)}
    for a in word_json["prefix"] + word_json["loop"]:
        atoms |= set(a)
    return spot.translate(f).intersects(spot_word(word_json, sorted(atoms)).as_automaton())


def dense_points(traj, dt):
    x, y, vx, vy, ax, ay = (np.asarray(traj[k], float) for k in ("x", "y", "vx", "vy", "ax", "ay"))
    if len(x) == 1:
        return np.array([[x[0], y[0]]])
    tau = np.linspace(0.0, dt, DENSE, endpoint=False)[None, :]
    px = x[:-1, None] + vx[:-1, None] * tau + 0.5 * ax[:, None] * tau ** 2
    py = y[:-1, None] + vy[:-1, None] * tau + 0.5 * ay[:, None] * tau ** 2
    return np.vstack([np.stack([px.ravel(), py.ravel()], 1), [[x[-1], y[-1]]]])


def wall_distance(occ, pts):
    walls = np.argwhere(occ).astype(float)
    if not len(walls):
        return np.full(len(pts), np.inf)
    out = np.empty(len(pts))
    for a in range(0, len(pts), 1024):
        q = pts[a:a + 1024, None, :]
        gap = np.maximum(np.maximum(walls[None] - q, q - walls[None] - 1.0), 0.0)
        out[a:a + 1024] = np.sqrt((gap ** 2).sum(2)).min(1)
    return out


def in_box(pts, b):
    return (pts[:, 0] >= b[0]) & (pts[:, 0] <= b[1]) & (pts[:, 1] >= b[2]) & (pts[:, 1] <= b[3])


def check(res, doc, kind, ab, occ) -> list:
    """Problems the oracles find in an exit-0 JSON result (empty: all good)."""
    problems = []
    spec = doc["spec"]["ltl"]
    if res.get("spec_satisfied") is not True:
        problems.append("spec_satisfied is not true")
    if not spot_holds(spec, res["verdict"]["word"]):
        problems.append(f"Spot: spec fails on the word {res['verdict']['word']['prefix']} "
                        f"({res['verdict']['word']['loop']})^w")
    traj = res["trajectory"]
    t = np.asarray(traj["t"], float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    pts = dense_points(traj, dt)
    rho_min = float(doc["controller"].get("rho_min", 1.0))
    d = wall_distance(occ, pts).min()
    if d < rho_min - 1e-6:
        problems.append(f"clearance {d:.4f} < rho_min {rho_min}")
    e = min(pts[:, 0].min(), occ.shape[0] - pts[:, 0].max(), pts[:, 1].min(), occ.shape[1] - pts[:, 1].max())
    if e < rho_min - 1e-6:  # the map's edge counts as a wall (1 m cells)
        problems.append(f"edge clearance {e:.4f} < rho_min {rho_min}")
    if kind == "avoid" and in_box(pts, doc["regions"][ab[1]]).any():
        problems.append(f"a ZOH point is inside the avoided region {ab[1]}")
    return problems


# ------------------------------------------------------------------------------ run
def first_move_changes_label(toml: Path, folder: Path, doc) -> bool:
    """Whether the LTL stage's reference enters or leaves a region on its first move (from rest)."""
    out = folder / "ltl.json"
    with contextlib.redirect_stderr(io.StringIO()):
        if main(["plan", str(toml), "--stage", "ltl", "--out", str(out)]) != 0:
            return False
    path = np.asarray(json.loads(out.read_text())["reference_path"], float)
    if len(path) < 2:
        return False
    return any(bool(in_box(path[:1], b)[0]) != bool(in_box(path[1:2], b)[0]) for b in doc["regions"].values())


def run_case(toml: Path, out: Path, time_limit: float):
    argv = ["plan", str(toml), "--out", str(out), "--time-limit", str(time_limit)]
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except Exception as e:  # a traceback is a bug too
            code = f"traceback {type(e).__name__}: {e}"
    return code, time.perf_counter() - t0, err.getvalue().strip()


def main_fuzz(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="number of cases (default 200)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--real", type=float, default=0.3, help="share of cases on the real maps (default 0.3)")
    ap.add_argument("--subprocess", type=int, default=3, help="cases also run as a subprocess (default 3)")
    ap.add_argument("--time-limit", type=float, default=20.0, help="HiGHS time limit per solve (s)")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--tight", action="store_true",
                    help="random maps with inflation 0.5 m below rho_min 0.8..1.2 m (use with --real 0)")
    ap.add_argument("--keep", type=Path, default=None,
                    help="copy each exit-1 case's folder (scenario.toml, map) here, as case<N>")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    real = [ROOT / "data" / "scenarios" / "simple.toml", ROOT / "data" / "scenarios" / "complex.toml"]
    mai = ROOT / "data" / "maps" / "movingai"
    movingai = sorted(mai.glob("*.map")) if mai.is_dir() else []
    print(f"real maps: {', '.join(p.name for p in real)}; MovingAI maps: "
          f"{len(movingai) if movingai else 'none (data/maps/movingai/ absent)'}")

    codes, reasons, bad, times = Counter(), Counter(), [], []
    kinds = Counter()
    sub_mismatch = 0
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        done = 0
        while done < args.n:
            folder = Path(tmp) / f"case{done}"
            folder.mkdir(exist_ok=True)
            if rng.random() < args.real:
                src = (real + movingai)[int(rng.integers(len(real) + len(movingai)))]
                case = real_map_case(rng, src, folder)
            else:
                case = random_map_case(rng, folder, args.tight)
            if case is None:
                continue
            doc, kind, ab, where = case
            toml = folder / "scenario.toml"
            toml.write_text(to_toml(doc))
            out = folder / "out.json"
            code, secs, err = run_case(toml, out, args.time_limit)
            label = code if isinstance(code, int) else "traceback"
            codes[label] += 1
            kinds[(kind, label)] += 1
            times.append((secs, where, doc["spec"]["ltl"], label))
            occ = load_scenario(toml).grid_map.occupied if label == 0 else None
            if label == 0:
                problems = check(json.loads(out.read_text()), doc, kind, ab, occ)
                if problems:
                    bad.append((where, doc, problems))
            elif label == 1:
                reason = err.split(": no plan: ", 1)[-1][:70]
                if "MILP is infeasible" in reason and first_move_changes_label(toml, folder, doc):
                    reason += " [label changes on the reference's first move]"
                reasons[reason] += 1
                if args.keep is not None:
                    shutil.copytree(folder, args.keep / f"case{done}", dirs_exist_ok=True)
                    (args.keep / f"case{done}" / "reason.txt").write_text(f"{where}\n{err}\n")
            if label not in (0, 1):
                bad.append((where, doc, [f"exit {code}: {err}"]))
            if done < args.subprocess:
                cp = subprocess.run([sys.executable, "-m", "tlnav_lib", "plan", str(toml), "--out",
                                     str(folder / "sub.json"), "--time-limit", str(args.time_limit)],
                                    capture_output=True, text=True, cwd=ROOT)
                if cp.returncode != code:
                    sub_mismatch += 1
                    print(f"  subprocess exit {cp.returncode} != in-process {code}: {cp.stderr.strip()[-600:]}")
            if args.verbose:
                print(f"{done:4d} exit {label} {secs:6.2f} s  {where}  {doc['spec']['ltl']}  {err[:100]}")
            done += 1
    total = time.perf_counter() - t_all

    print(f"\n{args.n} cases (seed {args.seed}) in {total:.1f} s")
    print("exit status: " + ", ".join(f"{k}: {codes.get(k, 0)}" for k in (0, 1, 2, 3, "traceback")))
    n_ok = codes.get(0, 0)
    n_bad0 = sum(1 for _, _, p in bad if not p[0].startswith("exit"))
    print(f"exit-0 results violating the spec (Spot) or the clearance/avoidance checks: {n_bad0} of {n_ok}")
    print(f"subprocess runs with a different exit status: {sub_mismatch} of {min(args.subprocess, args.n)}")
    print("per template (exit status: count):")
    for kind in sorted(TEMPLATES):
        print(f"  {kind:10s} " + ", ".join(f"{c}: {n}" for (k, c), n in sorted(kinds.items(), key=str) if k == kind))
    if reasons:
        print("exit-1 reasons:")
        for r, n in reasons.most_common():
            print(f"  {n:4d}  {r}")
    slow = max(times)
    print(f"slowest: {slow[0]:.2f} s, exit {slow[3]}, {slow[1]}, spec {slow[2]!r}")
    for where, doc, problems in bad:
        print(f"\nPROBLEM {where}: {problems}\n{to_toml(doc)}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main_fuzz())
