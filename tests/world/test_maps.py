"""Maps: loaders, text round trip, exact signed distances and inflation against brute force."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tlnav_lib import Box, GridMap, MapError, load_movingai_map, load_text_map, parse_text_map, save_text_map
from tlnav_lib.world.maps import load_image_map


def brute_signed_distance(occ: np.ndarray, s: float, p) -> float:
    """Distance from point p to the walls, by checking every cell of the grid: the map's edge is a
    wall too (the value is at most the distance to the edge, negative outside the map)."""
    nx, ny = occ.shape
    edge = min(p[0], p[1], nx * s - p[0], ny * s - p[1])
    return min(_brute_squares(occ, s, p), edge)


def _brute_squares(occ: np.ndarray, s: float, p) -> float:
    """Distance from point p to the union of wall squares (negative: to the free squares)."""
    x, y = p
    nx, ny = occ.shape

    def dist_to_square(i, j):
        dx = max(i * s - x, 0.0, x - (i + 1) * s)
        dy = max(j * s - y, 0.0, y - (j + 1) * s)
        return math.hypot(dx, dy)

    walls = [dist_to_square(i, j) for i in range(nx) for j in range(ny) if occ[i, j]]
    if not walls:
        return math.inf
    i, j = math.floor(x / s), math.floor(y / s)
    inside = 0 <= i < nx and 0 <= j < ny and occ[i, j]
    if not inside:
        return min(walls)
    free = [dist_to_square(a, b) for a in range(nx) for b in range(ny) if not occ[a, b]]
    to_edge = min(x, y, nx * s - x, ny * s - y)
    return -min(free + [to_edge])


grids = arrays(np.bool_, st.tuples(st.integers(1, 9), st.integers(1, 9)), elements=st.booleans())


@settings(max_examples=60, deadline=None)
@given(occ=grids, s=st.sampled_from([0.5, 1.0, 2.0]), seed=st.integers(0, 2**31 - 1))
def test_signed_distance_matches_brute_force(occ, s, seed):
    m = GridMap(occ, s)
    rng = np.random.default_rng(seed)
    pts = rng.uniform([-0.5 * s, -0.5 * s], [m.width + 0.5 * s, m.height + 0.5 * s], size=(25, 2))
    # include cell centres, corners and edge midpoints: the tricky places
    pts = np.vstack([pts, m.cell_centers([[0, 0], [m.nx - 1, m.ny - 1]]), [[s, s], [0.5 * s, s]]])
    got = m.signed_distance(pts)
    want = np.array([brute_signed_distance(occ, s, p) for p in pts])
    np.testing.assert_allclose(got, want, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(occ=grids, s=st.sampled_from([0.5, 1.0]), seed=st.integers(0, 2**31 - 1))
def test_centre_distances_on_demand_are_the_field_at_those_cells(occ, s, seed):
    """``centre_distance`` (cells computed when first asked for) against brute force at the cell
    centres, over three calls that share cells, and equal to the whole field once that exists."""
    m = GridMap(occ, s)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        cells = np.stack([rng.integers(0, m.nx, 12), rng.integers(0, m.ny, 12)], axis=1)
        want = [brute_signed_distance(occ, s, m.cell_center(i, j)) for i, j in cells]
        np.testing.assert_allclose(m.centre_distance(cells), want, atol=1e-9)
    assert "field" not in m._cache  # the whole field was not computed for it
    np.testing.assert_array_equal(m.centre_distance(cells), m.distance_field()[cells[:, 0], cells[:, 1]])


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(occ=grids, radius=st.floats(0.0, 3.0), s=st.sampled_from([0.5, 1.0]))
def test_inflation_is_a_euclidean_disc(occ, radius, s):
    m = GridMap(occ, s)
    inf = m.inflate(radius)
    for i in range(m.nx):
        for j in range(m.ny):
            d = brute_signed_distance(occ, s, m.cell_center(i, j))
            assert inf.occupied[i, j] == (occ[i, j] or d < radius), (i, j, d, radius)


def test_inflation_is_a_disc_not_a_square():
    occ = np.zeros((9, 9), bool)
    occ[4, 4] = True
    inf = GridMap(occ).inflate(2.0)
    # the diagonal cell (2, 2) has centre distance ~2.12 from the wall square: outside the disc ...
    assert not inf.occupied[2, 2]
    # ... but the straight cell (2, 4) is at distance 1.5 < 2: inside it
    assert inf.occupied[2, 4]
    # a square of side 2 m would have caught (2, 2); check the count against the disc (exact value)
    disc = sum(1 for i in range(9) for j in range(9)
               if brute_signed_distance(occ, 1.0, (i + 0.5, j + 0.5)) < 2.0)
    assert inf.occupied.sum() == disc


def test_negative_inflation_and_cell_size_rejected():
    with pytest.raises(MapError, match="inflation radius"):
        GridMap(np.zeros((3, 3), bool)).inflate(-1.0)
    with pytest.raises(MapError, match="cell size must be positive"):
        GridMap(np.zeros((3, 3), bool), -1.0)


@settings(max_examples=50, deadline=None)
@given(occ=grids)
def test_text_round_trip(occ, tmp_path_factory):
    m = GridMap(occ, 1.0)
    path = tmp_path_factory.mktemp("txt") / "m.txt"
    save_text_map(m, path)
    assert load_text_map(path) == m
    assert parse_text_map(m.to_text()).to_text() == m.to_text()


def test_text_orientation_first_line_is_top():
    m = parse_text_map("#..\n...\n..#\n")
    # top-left character is cell (0, ny-1); bottom-right is (nx-1, 0)
    assert m.occupied[0, 2] and m.occupied[2, 0]
    assert m.occupied.sum() == 2
    assert m.cell_of(0.2, 2.7) == (0, 2)
    assert m.cell_center(2, 0) == (2.5, 0.5)


def test_ragged_text_grid_names_the_line(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("....\n...\n....\n")
    with pytest.raises(MapError, match=r"bad.txt: line 2 has 3 characters but line 1 has 4"):
        load_text_map(p)


def test_unknown_text_character(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("..\n.x\n")
    with pytest.raises(MapError, match=r"line 2, column 2: unknown character 'x'"):
        load_text_map(p)


MOVINGAI = """type octile
height 4
width 6
map
@@@@@@
@.G..@
@.TTS@
@@OW.@
"""


def test_movingai_reader(tmp_path):
    p = tmp_path / "hand.map"
    p.write_text(MOVINGAI)
    m = load_movingai_map(p)
    assert m.shape == (6, 4)
    # row "@@OW.@" is the bottom row j = 0: cell (4, 0) is free, (2, 0) (O) and (3, 0) (W) blocked
    assert not m.occupied[4, 0] and m.occupied[2, 0] and m.occupied[3, 0]
    # "S" and "G" are free, "T" (trees) blocked
    assert not m.occupied[4, 1] and not m.occupied[2, 2] and m.occupied[2, 1]
    assert m.num_free == 7


def test_movingai_errors(tmp_path):
    p = tmp_path / "bad.map"
    p.write_text(MOVINGAI.replace("@.TTS@", "@.TxS@"))
    with pytest.raises(MapError, match=r"line 7, column 4: unknown MovingAI character 'x'"):
        load_movingai_map(p)
    p.write_text(MOVINGAI.replace("height 4", "height 5"))
    with pytest.raises(MapError, match="header says height 5 but the map has 4 lines"):
        load_movingai_map(p)
    p.write_text("type octile\nwidth 3\nmap\n...\n")
    with pytest.raises(MapError, match="no 'height' line"):
        load_movingai_map(p)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(MapError, match="not found"):
        load_text_map(tmp_path / "nope.txt")
    with pytest.raises(MapError, match="map image not found"):
        load_image_map(tmp_path / "nope.png")
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(MapError, match="broken.jpg: cannot read the image"):
        load_image_map(bad)


def test_image_loader_resamples_and_orients(tmp_path):
    from PIL import Image

    a = np.full((40, 60), 255, np.uint8)  # 40 rows x 60 columns of pixels
    a[:10, :10] = 0  # dark top-left block -> wall in the top-left cell of a 6 x 4 grid
    Image.fromarray(a).save(tmp_path / "m.png")
    m = load_image_map(tmp_path / "m.png", shape=(6, 4))
    assert m.shape == (6, 4)
    assert m.occupied[0, 3] and m.occupied.sum() == 1
    m2 = load_image_map(tmp_path / "m.png", shape=(6, 4), upsample=2)
    assert m2.shape == (12, 8) and m2.occupied[:2, 6:].all() and m2.occupied.sum() == 4


def test_box_and_cells():
    m = GridMap(np.zeros((10, 10), bool))
    b = Box(2.0, 4.0, 3.0, 5.0)
    cells = {tuple(c) for c in m.cells_in_box(b)}
    assert cells == {(2, 3), (3, 3), (2, 4), (3, 4)}
    assert b.shrink(1.0).as_list() == [3.0, 3.0, 4.0, 4.0]
    assert b.shrink(1.5) is None
    with pytest.raises(MapError, match="outside the map"):
        m.cell_of(10.0, 1.0)


def test_paper_maps_have_the_documented_sizes():
    from tlnav_lib import paper_scenario

    simple, complex_ = paper_scenario("simple"), paper_scenario("complex")
    assert simple.grid_map.shape == (54, 52)
    assert complex_.grid_map.shape == (104, 82)
    # the hand fixes documented in the scenario files are walls
    assert simple.grid_map.occupied[1, 26] and simple.grid_map.occupied[52, 2]
    assert complex_.grid_map.occupied[2:18, 80:82].all()
    # the outer walls of the Complex map are closed everywhere
    occ = complex_.grid_map.occupied
    assert occ[0, :].all() and occ[-1, :].all() and occ[:, 0].all() and occ[:, -1].all()
