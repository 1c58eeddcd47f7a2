"""Label changes that may move off the reference's steps (``MilpSettings.label_shift_steps``).

The tracking MILP keeps the motion in the reference's labels; where the safe corridor does not
reach a label on the step the reference changes it, the change moves a few steps, in order. Checked
here: the admissible phases against a brute-force enumeration of every allowed change schedule,
the moved labels' bounds against densely resampled random ZOH arcs, and whole plans (the cases the
spec fuzzer refused) against Spot on the flown word and brute-force wall distances.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tlnav_lib.tracking.labels import label_changes, labels_of
from tlnav_lib.world.maps import Box


def _walk(rng, n, size=10):
    path = [(0.5, 0.5)]
    while len(path) < n:
        x, y = path[-1]
        dx, dy = [(1, 0), (-1, 0), (0, 1), (0, -1)][rng.integers(4)]
        p = (min(max(x + dx, 0.5), size - 0.5), min(max(y + dy, 0.5), size - 0.5))
        if p != (x, y):
            path.append(p)
    return np.array(path)


def _runs(labels) -> list:
    """The label word with repeats removed (plain Python)."""
    out = []
    for row in map(tuple, np.asarray(labels, bool)):
        if not out or out[-1] != row:
            out.append(row)
    return out


REGIONS = {"a": Box(2, 5, 2, 6), "b": Box(5, 9, 0, 3), "c": Box(7, 8, 5, 9)}


@pytest.mark.parametrize("seed", range(6))
def test_phases_are_exactly_those_of_some_allowed_schedule(seed):
    """Brute force: every increasing schedule with each change within ``shift`` steps of the
    reference's, none crossing a pinned sample; the phases (step, block before, block after) it
    uses are exactly :func:`label_changes`' list."""
    rng = np.random.default_rng(seed)
    ref = _walk(rng, 18)
    lab = labels_of(ref, REGIONS)
    H = len(ref) - 1
    shift = int(rng.integers(1, 3))
    pins = [int(rng.integers(1, H))]
    ch = label_changes(ref, REGIONS, lab, shift=shift, pins=pins)
    c = np.flatnonzero((lab[:-1] != lab[1:]).any(axis=1))
    assert len(c) >= 2, "the walk should change labels"
    want = set()
    windows = [range(max(0, k - shift), min(H - 1, k + shift) + 1) for k in c]
    n_ok = 0
    for s in itertools.product(*windows):
        s = np.array(s)
        if (np.diff(s) < 1).any():
            continue
        block = np.array([(s < i).sum() for i in range(H + 1)])
        ref_block = np.array([(c < i).sum() for i in range(H + 1)])
        if any(block[p] != ref_block[p] for p in pins):
            continue
        n_ok += 1
        want |= {(k, int(block[k]), int(block[k + 1])) for k in range(H)}
        moved = ch.retimed(s)
        assert _runs(moved) == _runs(lab)  # the same labels in the same order
        assert (moved[pins] == lab[pins]).all()
    got = set(zip(ch.phase_step.tolist(), ch.phase_from.tolist(), ch.phase_to.tolist()))
    assert n_ok > 1 and got == want


def test_retimed_refuses_a_schedule_out_of_its_windows():
    ref = _walk(np.random.default_rng(0), 18)
    ch = label_changes(ref, REGIONS, labels_of(ref, REGIONS), shift=1)
    assert len(ch.steps) >= 2
    with pytest.raises(ValueError, match="increasing"):
        ch.retimed(ch.steps + 2)
    bad = ch.steps.copy()
    bad[1] = bad[0]
    with pytest.raises(ValueError, match="increasing"):
        ch.retimed(bad)


def _bezier(p0, c, p1, n=200):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * t * (1 - t) * c + t ** 2 * p1


def _in_bounds(rng, b, n, lo=-1.0, hi=11.0):
    lo_ = np.maximum(b[[0, 2]], lo)
    hi_ = np.minimum(b[[1, 3]], hi)
    if (lo_ > hi_).any():
        return None
    return lo_ + rng.random((n, 2)) * (hi_ - lo_)


@pytest.mark.parametrize("seed", range(4))
def test_moved_labels_bounds_keep_every_arc_in_its_labels(seed):
    """For labels moved off the waypoints (any allowed schedule), any samples and control point
    inside the bounds give an arc (densely resampled) on which the samples have exactly their moved
    labels and each region changes membership at most once, and only where the labels change."""
    rng = np.random.default_rng(100 + seed)
    ref = _walk(rng, 30)
    lab = labels_of(ref, REGIONS)
    ch = label_changes(ref, REGIONS, lab, shift=3)
    checked = 0
    for _ in range(5):
        s = []
        for j in range(len(ch.steps)):  # a random increasing schedule inside the windows
            lo = max(int(ch.lo[j]), s[-1] + 1 if s else 0)
            s.append(int(rng.integers(lo, int(ch.hi[j]) + 1)) if lo <= ch.hi[j] else None)
        if None in s:
            continue
        moved = ch.retimed(s)
        lb = ch.bounds(s)
        assert (lb.labels == moved).all()
        for k in range(len(ref) - 1):
            y0 = _in_bounds(rng, lb.sample[k], 20)
            y1 = _in_bounds(rng, lb.sample[k + 1], 20)
            q = _in_bounds(rng, lb.control[k], 20)
            if y0 is None or y1 is None or q is None:
                continue  # these bounds admit no motion: nothing to check (the MILP would be infeasible)
            for p0, c, p1 in zip(y0, q, y1):
                arc = labels_of(_bezier(p0, c, p1), REGIONS)
                assert (arc[0] == moved[k]).all() and (arc[-1] == moved[k + 1]).all()
                flips = (arc[1:] != arc[:-1]).sum(axis=0)
                assert (flips <= (moved[k] != moved[k + 1])).all()
                checked += 1
    assert checked > 500


# ---- whole plans ---------------------------------------------------------------------------------
# Found by a random search (15 x 23 map, inflation 0.5 m < rho_min = 1.2 m): the reference enters
# g1 at a cell whose safe boxes, shrunk by rho_min, do not reach into g1; two steps earlier they do.
SHIFT_WALLS = [(0, 0), (0, 1), (1, 0), (1, 1), (1, 8), (1, 9), (2, 0), (2, 1), (2, 8), (2, 9), (3, 0), (3, 1),
               (3, 10), (3, 11), (3, 12), (3, 13), (4, 12), (4, 13), (4, 14), (4, 15), (5, 12), (5, 13), (5, 14),
               (5, 15), (6, 1), (6, 2), (6, 3), (6, 4), (6, 5), (7, 1), (7, 2), (7, 3), (7, 4), (7, 5), (7, 13),
               (7, 14), (7, 15), (7, 16), (7, 17), (8, 1), (8, 2), (8, 3), (8, 4), (8, 5), (8, 9), (8, 10), (9, 1),
               (9, 2), (9, 3), (9, 4), (9, 5), (9, 21), (9, 22), (10, 21), (10, 22), (11, 15), (11, 21), (11, 22),
               (12, 15), (12, 21), (12, 22), (13, 15), (13, 20), (13, 21), (13, 22), (14, 15)]


def _shift_scenario(spec="F g1", regions=None):
    from oracles import make_scenario

    occ = np.zeros((15, 23), bool)
    occ[tuple(np.array(SHIFT_WALLS).T)] = True
    return make_scenario(occ, (3.5, 5.5), regions or {"g1": [10, 15, 12, 14]}, spec, rho_min=1.2, inflate=0.5)


def _flown_runs(res, regions):
    """The flown label word with repeats removed, from densely resampled ZOH arcs (plain numpy)."""
    from oracles import dense_zoh

    tr = res.tracking
    pts, _ = dense_zoh(tr, float(tr.t[1] - tr.t[0]), per_step=50)
    return pts, _runs(labels_of(pts, regions))


def test_label_change_moved_where_the_corridor_misses_the_label():
    from tlnav_lib.errors import InfeasibleError
    from tlnav_lib.pipeline import run
    from tlnav_lib.tracking.milp import MilpSettings

    from oracles import brute_force_wall_distance, edge_distance, spot_holds

    sc = _shift_scenario()
    with pytest.raises(InfeasibleError, match="reference's label there"):
        run(sc, milp_settings=MilpSettings(label_shift_steps=0))  # the time-locked labels are refused
    res = run(sc)
    assert res.spec_satisfied
    assert any("label change(s) moved" in w for w in res.tracking.warnings)
    regions = {n: r.box for n, r in sc.regions.items()}
    pts, runs = _flown_runs(res, regions)
    assert runs == [(False,), (True,)]  # outside g1, then inside it for good: the reference's word
    assert spot_holds(sc.spec, res.verdict.word, ["g1"])
    d = np.minimum(brute_force_wall_distance(sc.grid_map, pts), edge_distance(sc.grid_map, pts))
    assert d.min() >= sc.controller.rho_min - 1e-6


def test_ordered_visits_keep_their_order_when_a_change_moves():
    """Two regions in order (g0 first, on the way): the moved change keeps g0 before g1, and the
    flown word (dense) is the reference's with repeats."""
    from tlnav_lib.pipeline import run

    from oracles import brute_force_wall_distance, edge_distance, spot_holds

    regions = {"g0": [2, 6, 6, 9], "g1": [10, 15, 12, 14]}
    sc = _shift_scenario("F(g0 & F g1)", regions)
    res = run(sc)
    assert res.spec_satisfied
    boxes = {n: r.box for n, r in sc.regions.items()}
    pts, runs = _flown_runs(res, boxes)
    ref_runs = _runs(labels_of(res.reference if hasattr(res, "reference") else res.tracking.reference, boxes))
    assert runs == ref_runs
    assert spot_holds(sc.spec, res.verdict.word, ["g0", "g1"])
    d = np.minimum(brute_force_wall_distance(sc.grid_map, pts), edge_distance(sc.grid_map, pts))
    assert d.min() >= sc.controller.rho_min - 1e-6


def test_a_shift_too_short_is_refused_with_the_window_named():
    from tlnav_lib.errors import InfeasibleError
    from tlnav_lib.pipeline import run
    from tlnav_lib.tracking.milp import MilpSettings

    with pytest.raises(InfeasibleError, match=r"even with each label change moved up to 1 steps .*label_shift_steps"):
        run(_shift_scenario(), milp_settings=MilpSettings(label_shift_steps=1))


def test_a_region_with_no_safe_point_is_refused_by_name():
    """g2 (every point within 1 m of the wall cells left of it, so none rho_min = 1.2 m away) must be visited first: no
    move of the label changes helps. Time-locked, this read "the corridor does not reach the part
    of the map with the reference's label"; now the refusal names the region that cannot be entered."""
    from tlnav_lib.errors import InfeasibleError
    from tlnav_lib.pipeline import run

    sc = _shift_scenario("F(g2 & F g1)", {"g1": [10, 15, 12, 14], "g2": [3, 4, 8, 10]})
    with pytest.raises(InfeasibleError, match=r"goal 'g2' \[3, 4\] x \[8, 10\] has no point 1.2 m \(rho_min\) away from the walls"):
        run(sc)
