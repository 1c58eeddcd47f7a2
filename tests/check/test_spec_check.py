"""spec_check: the trajectory's word of labels and LTL on lasso words, against independent oracles.

Oracles: Spot decides membership of lasso words (``spot.parse_word`` + ``intersects``); a dense
brute-force sampler of the same ZOH curves decides what the word of labels must contain; hand
cases whose crossing times are solved on paper.
"""

import json
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from tlnav_lib.check.spec_check import (
    LabelWord,
    TrajectoryError,
    check_spec,
    holds,
    label_word,
    verify_trajectory,
)
from tlnav_lib.errors import TlnavError
from tlnav_lib.logic.ltl import Formula, atom, parse_ltl
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import OBSTACLE

spot = pytest.importorskip("spot")

ATOMS = ("a", "b", "c")


# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------

def rollout(x0, y0, vx0, vy0, ax, ay, dt):
    """Samples of the ZOH double integrator (exact, step by step)."""
    H = len(ax)
    x, y, vx, vy = (np.zeros(H + 1) for _ in range(4))
    x[0], y[0], vx[0], vy[0] = x0, y0, vx0, vy0
    for k in range(H):
        x[k + 1] = x[k] + vx[k] * dt + 0.5 * ax[k] * dt * dt
        y[k + 1] = y[k] + vy[k] * dt + 0.5 * ay[k] * dt * dt
        vx[k + 1] = vx[k] + ax[k] * dt
        vy[k + 1] = vy[k] + ay[k] * dt
    return x, y, vx, vy, np.asarray(ax, float), np.asarray(ay, float)


def letters(word):
    return [set(a) for a in word.prefix + word.loop]


def spot_word(word):
    def letter(a):
        return " & ".join(p if p in a else f"!{p}" for p in ATOMS)

    cycle = "cycle{" + "; ".join(letter(a) for a in word.loop) + "}"
    if word.prefix:
        return spot.parse_word("; ".join(letter(a) for a in word.prefix) + "; " + cycle)
    return spot.parse_word(cycle)


def spot_holds(text, word):
    return spot.translate(spot.formula(text)).intersects(spot_word(word).as_automaton())


def random_formula(rng, depth):
    """A random tlnav formula over a, b, c using every operator the ltl module supports."""
    if depth == 0 or rng.random() < 0.15:
        r = rng.random()
        if r < 0.08:
            return Formula("true")
        if r < 0.16:
            return Formula("false")
        return atom(ATOMS[rng.integers(3)])
    ops = ["!", "X", "F", "G", "&", "|", "->", "<->", "U", "R", "W", "M"]
    op = ops[rng.integers(len(ops))]
    if op in ("!", "X", "F", "G"):
        return Formula(op, (random_formula(rng, depth - 1),))
    return Formula(op, (random_formula(rng, depth - 1), random_formula(rng, depth - 1)))


def random_word(rng):
    def letter():
        return frozenset(p for p in ATOMS if rng.random() < 0.5)

    return LabelWord(prefix=[letter() for _ in range(rng.integers(0, 5))],
                     loop=[letter() for _ in range(rng.integers(1, 5))])


_SPOT_OPS = None


def from_spot(f):
    """Spot formula -> tlnav Formula (n-ary & and | folded left), by an explicit stack."""
    global _SPOT_OPS
    if _SPOT_OPS is None:
        _SPOT_OPS = {spot.op_Not: "!", spot.op_X: "X", spot.op_F: "F", spot.op_G: "G",
                     spot.op_Implies: "->", spot.op_Equiv: "<->", spot.op_U: "U",
                     spot.op_R: "R", spot.op_W: "W", spot.op_M: "M",
                     spot.op_And: "&", spot.op_Or: "|"}
    k = f.kind()
    if k == spot.op_tt:
        return Formula("true")
    if k == spot.op_ff:
        return Formula("false")
    if k == spot.op_ap:
        return atom(f.ap_name())
    kids = [from_spot(c) for c in f]
    op = _SPOT_OPS[k]
    out = kids[0]
    if op in ("!", "X", "F", "G"):
        return Formula(op, (out,))
    for c in kids[1:]:
        out = Formula(op, (out, c))
    return out


def dense_labels(x, y, vx, vy, ax, ay, dt, regions, n_per_step):
    """Brute force: times (M,) and labels (M, R) at n_per_step equally spaced instants per step
    plus the last sample."""
    H = len(ax)
    tau = np.arange(n_per_step) / n_per_step * dt
    px = (x[:-1, None] + vx[:-1, None] * tau + 0.5 * ax[:, None] * tau ** 2).ravel()
    py = (y[:-1, None] + vy[:-1, None] * tau + 0.5 * ay[:, None] * tau ** 2).ravel()
    px = np.append(px, x[-1])
    py = np.append(py, y[-1])
    t = np.append((np.arange(H)[:, None] * dt + tau).ravel(), H * dt)
    inside = np.stack([(px >= b.x_min) & (px <= b.x_max) & (py >= b.y_min) & (py <= b.y_max)
                       for b in regions.values()], axis=1)
    return t, inside


def label_at(t, x, y, vx, vy, ax, ay, dt, regions):
    """Independent evaluation of the label at time t on the ZOH curve."""
    H = len(ax)
    k = min(int(math.floor(t / dt + 1e-12)), H - 1)
    tau = t - k * dt
    px = x[k] + vx[k] * tau + 0.5 * ax[k] * tau ** 2
    py = y[k] + vy[k] * tau + 0.5 * ay[k] * tau ** 2
    return frozenset(n for n, b in regions.items()
                     if b.x_min <= px <= b.x_max and b.y_min <= py <= b.y_max)


# ----------------------------------------------------------------------------------------
# holds() against Spot
# ----------------------------------------------------------------------------------------

def test_holds_agrees_with_spot_on_random_formulas_and_words():
    rng = np.random.default_rng(20240611)
    cases = 0
    for _ in range(300):
        f = random_formula(rng, depth=int(rng.integers(1, 5)))
        text = f.to_str(full_parens=True)
        assert parse_ltl(text) == f  # the text both parsers read
        w = random_word(rng)
        assert holds(f, w) == spot_holds(text, w), (text, str(w))
        assert holds(text, w) == holds(f, w)
        cases += 1
    assert cases == 300


def test_holds_agrees_with_spot_randltl():
    gen = spot.randltl(list(ATOMS), seed=7, tree_size=(5, 20),
                       ltl_priorities="xor=0,ap=3")
    rng = np.random.default_rng(3)
    n = 0
    for sf in gen:
        if n == 200:
            break
        f = from_spot(sf)
        for _ in range(2):
            w = random_word(rng)
            assert holds(f, w) == spot_holds(str(sf), w), (str(sf), str(w))
        n += 1


@pytest.mark.parametrize("text, expected", [
    ("a", True), ("X a", False), ("X c", True), ("X X a", False), ("X X b", True), ("G F b", True), ("F G b", False),
    ("a U b", False), ("(a | c) U b", True), ("b R c", False), ("G(b -> X !b)", True),
    ("c W b", False), ("a M c", False), ("c M (a | c)", True), ("true", True), ("false", False), ("undefined_name", False),
    ("G !undefined_name", True),
])
def test_holds_hand_cases(text, expected):
    # a, c, then ({b}, {})^ω
    w = LabelWord(prefix=[{"a"}, {"c"}], loop=[{"b"}, set()])
    assert holds(text, w) is expected
    if "undefined" not in text:
        assert spot_holds(text, w) is expected


def test_thousand_nested_next_by_construction():
    depth = 1000
    f = atom("a")
    for _ in range(depth):
        f = Formula("X", (f,))
    # prefix of 7, loop of 5 with 'a' only at loop position 3
    loop = [set(), set(), set(), {"a"}, set()]
    w = LabelWord(prefix=[set()] * 7, loop=loop)
    pos = 7 + (depth - 7) % 5
    assert holds(f, w) is (pos == 7 + 3)
    # shifting the 'a' to that position makes it true
    loop2 = [set()] * 5
    loop2[(depth - 7) % 5] = {"a"}
    assert holds(f, LabelWord(prefix=[set()] * 7, loop=loop2)) is True
    # 1000 nested F / G alternations also evaluate without recursion
    w2 = LabelWord(prefix=[], loop=[{"a"}, set()])
    for inner, expected in (("F", True), ("G", False)):  # G F ... G F a  /  F G ... F G a
        g = atom("a")
        for i in range(depth):
            g = Formula(inner if i % 2 == 0 else {"F": "G", "G": "F"}[inner], (g,))
        assert holds(g, w2) is expected


# ----------------------------------------------------------------------------------------
# label_word: exactness against dense sampling
# ----------------------------------------------------------------------------------------

def random_trajectory(rng, H=10, dt=1.0):
    ax, ay = rng.uniform(-3, 3, H), rng.uniform(-3, 3, H)
    x0, y0 = rng.uniform(3, 7, 2)
    vx0, vy0 = rng.uniform(-1, 1, 2)
    # damp toward the centre so the path stays near the boxes
    x, y, vx, vy, _, _ = rollout(x0, y0, vx0, vy0, np.zeros(H), np.zeros(H), dt)
    axs, ays = np.zeros(H), np.zeros(H)
    px, py, pvx, pvy = x0, y0, vx0, vy0
    for k in range(H):
        axs[k] = ax[k] - 0.6 * pvx - 0.3 * (px - 5)
        ays[k] = ay[k] - 0.6 * pvy - 0.3 * (py - 5)
        px, py = px + pvx * dt + 0.5 * axs[k] * dt * dt, py + pvy * dt + 0.5 * ays[k] * dt * dt
        pvx, pvy = pvx + axs[k] * dt, pvy + ays[k] * dt
    return rollout(x0, y0, vx0, vy0, axs, ays, dt)


def random_regions(rng, n=5):
    out = {}
    for i in range(n):
        cx, cy = rng.uniform(2, 8, 2)
        w, h = rng.uniform(0.3, 3, 2)
        out[f"r{i}"] = Box(cx - w, cx + w, cy - h, cy + h)
    return out


@pytest.mark.parametrize("seed", range(12))
def test_label_word_contains_everything_dense_sampling_sees(seed):
    rng = np.random.default_rng(seed)
    dt, N = 1.0, 20_000
    traj = random_trajectory(rng, dt=dt)
    regions = random_regions(rng)
    w = label_word(*traj, dt, regions)
    assert w.loop == (w.letters[-1],) and len(w.loop) == 1
    L = w.letters
    s = np.array(w.times)
    assert all(L[i] != L[i + 1] for i in range(len(L) - 1))  # stutter-free
    assert np.all(np.diff(s) >= 0)
    t_dense, dense = dense_labels(*traj, dt, regions, N)
    exact = np.array([[name in a for name in regions] for a in L], dtype=bool).reshape(len(L), -1)
    # Each dense sample must carry the exact word's letter active at that time (a letter at a
    # breakpoint holds at that instant, the next one from just after it).
    i = np.searchsorted(s, t_dense, side="left")
    tie = (i < len(s)) & (s[np.minimum(i, len(s) - 1)] == t_dense)
    i = np.where(tie, i, i - 1)
    bad = np.flatnonzero(np.any(exact[i] != dense, axis=1))
    assert len(bad) == 0, (t_dense[bad[0]], dense[bad[0]], L[i[bad[0]]])
    hit = np.zeros(len(L), dtype=bool)
    hit[i] = True
    # so the stutter-collapsed dense word is a subsequence of the exact one, in the same order
    assert np.all(np.diff(i) >= 0)
    # Letters no dense sample saw are shorter than the dense spacing and exist on the curve.
    spacing = dt / N
    for i in np.flatnonzero(~hit):
        assert i < len(L) - 1
        assert s[i + 1] - s[i] <= spacing + 1e-12
        probes = (s[i], 0.5 * (s[i] + s[i + 1]))
        assert any(label_at(t, *traj, dt, regions) == L[i] for t in probes)


def test_straight_motion_grazing_a_box_corner():
    # (0,0) -> (2,2) in 1 s; the corner (1,1) of the box is touched at t = 0.5 s only.
    traj = rollout(0.0, 0.0, 2.0, 2.0, [0.0], [0.0], 1.0)
    regions = {"b": Box(1.0, 3.0, -3.0, 1.0)}
    w = label_word(*traj, 1.0, regions)
    assert letters(w) == [set(), {"b"}, set()]
    assert w.times[1] == 0.5 and w.steps[1] == 0
    # the samples alone never see b
    assert not any(regions["b"].contains(np.stack([traj[0], traj[1]], axis=1)))


def test_parabolic_arc_dips_into_a_region_between_samples():
    # y(τ) = 2τ - 2τ²: 0 at both samples, 0.5 at τ = 0.5; x moves at 1 m/s.
    traj = rollout(0.0, 0.0, 1.0, 2.0, [0.0], [-4.0], 1.0)
    regions = {"g": Box(-1.0, 5.0, 0.3, 1.0)}
    assert not regions["g"].contains(np.stack([traj[0], traj[1]], axis=1)).any()
    w = label_word(*traj, 1.0, regions)
    assert letters(w) == [set(), {"g"}, set()]
    # enters where 2τ - 2τ² = 0.3
    assert w.times[1] == pytest.approx((1 - math.sqrt(1 - 0.6)) / 2, abs=1e-12)
    assert check_spec("F g", w).satisfied
    # tangency: the arc's apex touches y_min = 0.5 exactly
    w2 = label_word(*traj, 1.0, {"g": Box(-1.0, 5.0, 0.5, 1.0)})
    assert letters(w2) == [set(), {"g"}, set()] and w2.times[1] == 0.5
    # just above the apex: never
    w3 = label_word(*traj, 1.0, {"g": Box(-1.0, 5.0, 0.5 + 1e-9, 1.0)})
    assert letters(w3) == [set()]


def test_label_word_speed_2000_steps_10_regions():
    rng = np.random.default_rng(1)
    traj = random_trajectory(rng, H=2000, dt=0.2)
    regions = random_regions(rng, 10)
    label_word(*traj, 0.2, regions)  # warm up
    t = time.perf_counter()
    w = label_word(*traj, 0.2, regions)
    assert time.perf_counter() - t < 0.2
    assert len(w) > 10


# ----------------------------------------------------------------------------------------
# lassos
# ----------------------------------------------------------------------------------------

def back_and_forth():
    """-1 (rest) -> 1 (rest) in 2 steps, then 1 -> 2 -> 1 (rest) in 4 steps, dt = 1 s."""
    return rollout(-1.0, 0.0, 0.0, 0.0, [2.0, -2.0, 1.0, -1.0, -1.0, 1.0], [0.0] * 6, 1.0)


LASSO_REGIONS = {"s": Box(-1.5, -0.5, -1, 1), "q": Box(0.9, 1.2, -1, 1), "r": Box(1.8, 3.0, -1, 1)}


def test_loop_start_word_by_hand():
    traj = back_and_forth()
    assert traj[0][2] == 1.0 and traj[0][6] == 1.0 and traj[2][6] == 0.0
    w = label_word(*traj, 1.0, LASSO_REGIONS, loop_start=2)
    assert [set(a) for a in w.prefix] == [{"s"}, set()]
    # loop: q, gap, r, gap (the return into q wraps onto the loop's first letter)
    assert [set(a) for a in w.loop] == [{"q"}, set(), {"r"}, set()]
    # q is first entered in step 1 where 2τ - τ² = 0.9: τ = 1 - sqrt(0.1)
    assert w.times[2] == pytest.approx(1 + 1 - math.sqrt(0.1), abs=1e-12) and w.steps[2] == 1
    # s is left at -1 + τ² = -0.5
    assert w.times[1] == pytest.approx(math.sqrt(0.5), abs=1e-12)
    assert holds("G F r & G F q & F G !s", w)
    assert not holds("F G q", w)
    # without the loop the vehicle rests in q forever
    w0 = label_word(*traj, 1.0, LASSO_REGIONS)
    assert [set(a) for a in w0.loop] == [{"q"}]
    assert letters(w0) == [{"s"}, set(), {"q"}, set(), {"r"}, set(), {"q"}]
    assert holds("F G q", w0) and not holds("G F r", w0)


def test_loop_from_sample_zero_and_constant_loop():
    traj = rollout(1.0, 0.0, 0.0, 0.0, [1.0, -1.0, -1.0, 1.0], [0.0] * 4, 1.0)
    w = label_word(*traj, 1.0, LASSO_REGIONS, loop_start=0)
    assert w.prefix == () and [set(a) for a in w.loop] == [{"q"}, set(), {"r"}, set()]
    # a loop that never changes label is one letter; the prefix letter equal to it merges
    w2 = label_word(*back_and_forth(), 1.0, {"big": Box(-2, 3, -1, 1)}, loop_start=2)
    assert w2.prefix == () and w2.loop == (frozenset({"big"}),)
    assert w2.times == (0.0,) and w2.steps == (0,)


def test_loop_start_errors():
    traj = back_and_forth()
    with pytest.raises(TrajectoryError, match="does not return"):
        label_word(*traj, 1.0, LASSO_REGIONS, loop_start=1)
    with pytest.raises(TrajectoryError, match="loop_start"):
        label_word(*traj, 1.0, LASSO_REGIONS, loop_start=6)
    x, y, vx, vy, ax, ay = traj
    bad = x.copy()
    bad[3] += 0.1
    with pytest.raises(TrajectoryError, match="sample 3"):
        label_word(bad, y, vx, vy, ax, ay, 1.0, LASSO_REGIONS)
    with pytest.raises(TlnavError, match="one value per step"):
        label_word(x, y, vx, vy, ax[:-1], ay, 1.0, LASSO_REGIONS)
    with pytest.raises(TrajectoryError, match="non-empty loop"):
        LabelWord(prefix=[set()], loop=[])


# ----------------------------------------------------------------------------------------
# obstacle (sampled)
# ----------------------------------------------------------------------------------------

def corridor_map():
    """12 x 5 cells of 1 m, walls on the border: free space [1, 11] x [1, 4] m."""
    occ = np.zeros((12, 5), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return GridMap(occ, 1.0)


def test_obstacle_between_samples_is_seen_by_the_interior_samples():
    gm = corridor_map()
    # y(τ) = 2.5 + 4τ - 4τ²: 2.5 m at both samples (clearance 1.5 m), apex 3.5 m at τ = 0.5
    # (clearance 0.5 m to the top wall at y = 4 m); x = 5 m is far from the side walls.
    traj = rollout(5.0, 2.5, 0.0, 4.0, [0.0], [-8.0], 1.0)
    assert np.all(gm.signed_distance(np.stack([traj[0], traj[1]], axis=1)) == 1.5)
    w = label_word(*traj, 1.0, {}, grid_map=gm, rho_min=0.4)
    assert letters(w) == [set()]
    w = label_word(*traj, 1.0, {}, grid_map=gm, rho_min=1.0)
    assert letters(w) == [set(), {OBSTACLE}, set()]
    # clearance 1.0 m is crossed where 0.5 + 4τ - 4τ² = 1, i.e. τ = (1 - sqrt(0.5)) / 2;
    # sampled at 16 interior instants, so the reported entry is the first sample past it
    entry = (1 - math.sqrt(0.5)) / 2
    assert entry <= w.times[1] <= entry + 1 / 17
    v = check_spec("G !obstacle", w)
    assert not v.satisfied and v.invariant_failures[0][2] == 0
    assert v.describe().startswith("spec 'G !obstacle' violated: G !obstacle fails first at t = ")


# ----------------------------------------------------------------------------------------
# check_spec: witnesses and describe()
# ----------------------------------------------------------------------------------------

CORRIDOR_REGIONS = {"g1": Box(9, 11, 1, 4), "g2": Box(5, 6, 1, 4)}


def to_g1_and_stop():
    # 1.5 -> 9.5 m: +0.5 m/s² for 4 s then -0.5 m/s² for 4 s, at y = 2.5 m
    return rollout(1.5, 2.5, 0.0, 0.0, [0.5] * 4 + [-0.5] * 4, [0.0] * 8, 1.0)


def to_g1_and_back():
    # ... then 9.5 -> 5.5 m: -0.25 m/s² for 4 s, +0.25 m/s² for 4 s
    return rollout(1.5, 2.5, 0.0, 0.0, [0.5] * 4 + [-0.5] * 4 + [-0.25] * 4 + [0.25] * 4,
                   [0.0] * 16, 1.0)


def test_ordered_goals_violated_when_the_vehicle_stops_at_g1():
    traj = to_g1_and_stop()
    assert traj[0][-1] == 9.5 and traj[2][-1] == 0.0
    v = verify_trajectory("F(g1 & F g2)", SimpleNamespace(
        **dict(zip(("x", "y", "vx", "vy", "ax", "ay"), traj))), CORRIDOR_REGIONS,
        grid_map=corridor_map(), rho_min=0.4, dt=1.0)
    assert not v.satisfied
    assert letters(v.word) == [set(), {"g2"}, set(), {"g1"}]
    assert v.witnesses == (("F(g1 & F g2)", None, None),)
    assert "never reached" in v.describe() and "F(g1 & F g2)" in v.describe()
    json.dumps(v.to_json())


def test_ordered_goals_satisfied_when_the_vehicle_returns_to_g2():
    traj = to_g1_and_back()
    assert traj[0][-1] == 5.5
    tr = SimpleNamespace(**dict(zip(("x", "y", "vx", "vy", "ax", "ay"), traj)),
                         t=np.arange(len(traj[0])) * 1.0)
    v = verify_trajectory("F(g1 & F g2) & G !obstacle", tr, CORRIDOR_REGIONS,
                          grid_map=corridor_map(), rho_min=0.4, dt=1.0)
    assert v.satisfied, v.describe()
    # x(t) = 5.5 + 2 s - s²/4 for s = t - 4 reaches 9 at s = 4 - sqrt(2)
    ((text, t, k),) = v.witnesses
    assert text == "F(g1 & F g2)" and t == pytest.approx(8 - math.sqrt(2), abs=1e-9) and k == 6
    assert v.invariant_failures == ()
    assert "holds" in v.describe()
    data = json.loads(json.dumps(v.to_json()))
    assert data["satisfied"] is True and data["word"]["loop"] == [["g2"]]


def test_forbidden_region_names_first_entry_time():
    traj = to_g1_and_stop()
    w = label_word(*traj, 1.0, CORRIDOR_REGIONS)
    v = check_spec("F g1 & G !g2", w)
    assert not v.satisfied
    # 1.5 + t²/4 = 5  ->  t = sqrt(14)
    ((text, t, k),) = v.invariant_failures
    assert text == "G !g2" and t == pytest.approx(math.sqrt(14), abs=1e-9) and k == 3
    assert v.witnesses[0][0] == "F g1" and v.witnesses[0][2] == 6
    msg = v.describe()
    assert "G !g2" in msg and "t = 3.742 s (step 3)" in msg and "{g2}" in msg
    # clearance: the start is 0.5 m from the left wall, below rho_min = 1 m
    v2 = check_spec("G !obstacle", label_word(*traj, 1.0, CORRIDOR_REGIONS,
                                              grid_map=corridor_map(), rho_min=1.0))
    assert not v2.satisfied and v2.invariant_failures[0][1:] == (0.0, 0)


def test_until_witness_and_label_word_json():
    traj = to_g1_and_back()
    w = label_word(*traj, 1.0, CORRIDOR_REGIONS)
    v = check_spec("!g1 U g2", w)
    assert v.satisfied and v.witnesses[0][0] == "!g1 U g2"
    assert v.witnesses[0][1] == pytest.approx(math.sqrt(14), abs=1e-9)
    assert json.loads(json.dumps(w.to_json()))["prefix"][1] == ["g2"]
