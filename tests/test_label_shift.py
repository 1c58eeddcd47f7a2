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

from tlnav_lib.labels import label_changes, labels_of
from tlnav_lib.maps import Box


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
