"""Image maps are resampled faithfully: the grid agrees with the picture cell by cell.

Oracles: grids we draw ourselves (so the right answer is known), the dark-pixel fraction of each
cell measured here with PIL crops (not the loader's exact-overlap code), the wall edges found here
by differencing pixel rows, and what the paper's Figure 2 shows for the Simple map.
"""

import numpy as np
import pytest
from PIL import Image

from tlnav_lib import data_path, paper_scenario
from tlnav_lib.world.maps import image_lattice, load_image_map


def _dark(path, threshold=0.5):
    return np.asarray(Image.open(path).convert("L"), float) / 255.0 < threshold


def _render(grid, pitch, crop, noise_seed=None):
    """Picture (uint8, top row first) of ``grid[i, j]`` drawn at ``pitch`` px per cell, cut by ``crop`` px per side."""
    nx, ny = grid.shape
    top_first = grid[:, ::-1].T  # (rows, cols), top row first
    w, h = int(round(nx * pitch)), int(round(ny * pitch))
    col = np.minimum((np.arange(w) + 0.5) / pitch, nx - 1).astype(int)
    row = np.minimum((np.arange(h) + 0.5) / pitch, ny - 1).astype(int)
    img = np.where(top_first[np.ix_(row, col)], 0, 255).astype(np.int16)
    left, top, right, bottom = crop
    img = img[top:h - bottom, left:w - right]
    if noise_seed is not None:  # JPEG-like noise: grey levels off by up to 40
        img = img + np.random.default_rng(noise_seed).integers(-40, 41, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _walled_grid(nx, ny, seed):
    """A random map with 2-cell outer walls and 2-cell-thick inner wall segments."""
    rng = np.random.default_rng(seed)
    g = np.zeros((nx, ny), bool)
    g[:2, :] = g[-2:, :] = g[:, :2] = g[:, -2:] = True
    for _ in range(6):
        i, j = rng.integers(2, nx - 4), rng.integers(2, ny - 4)
        if rng.random() < 0.5:
            g[i:i + rng.integers(3, nx // 2), j:j + 2] = True
        else:
            g[i:i + 2, j:j + rng.integers(3, ny // 2)] = True
    return g


@pytest.mark.parametrize("seed, pitch, crop", [(0, 10.28, (6, 5, 5, 6)), (1, 9.37, (4, 3, 2, 7)),
                                               (2, 12.6, (0, 0, 0, 0)), (3, 8.0, (0, 0, 0, 0))])
def test_a_drawn_grid_is_recovered_exactly(tmp_path, seed, pitch, crop):
    grid = _walled_grid(34, 27, seed)
    Image.fromarray(_render(grid, pitch, crop, noise_seed=seed)).save(tmp_path / "m.png")
    m = load_image_map(tmp_path / "m.png", shape=(34, 27))
    np.testing.assert_array_equal(m.occupied, grid)


def test_a_picture_that_fits_the_stretch_keeps_it():
    dark = np.zeros((40, 60), bool)
    dark[:10, :10] = True
    lat = image_lattice(dark, (6, 4))
    assert (lat.x0, lat.px, lat.y0, lat.py) == (0.0, 10.0, 0.0, 10.0)
    # and so does the Complex map's picture (MATLAB's 52 x 41 grid, drawn edge to edge)
    cx = image_lattice(_dark(data_path("maps", "complexMap.jpg")), (52, 41))
    assert (cx.x0, cx.y0) == (0.0, 0.0) and cx.px == pytest.approx(542 / 52) and cx.py == pytest.approx(427 / 41)


def _edges(dark, axis, min_count=20):
    """Pixel boundaries where at least ``min_count`` pixel rows (or columns) change dark <-> light."""
    change = np.diff(dark.astype(np.int8), axis=axis) != 0
    counts = change.sum(axis=1 - axis)
    return np.nonzero(counts >= min_count)[0] + 1


@pytest.mark.parametrize("name, shape", [("simpleMap.jpg", (54, 52)), ("complexMap.jpg", (52, 41))])
def test_paper_picture_and_grid_agree_cell_by_cell(name, shape):
    path = data_path("maps", name)
    dark = _dark(path)
    lat = image_lattice(dark, shape)
    cols, rows = shape
    # every wall edge of the picture lies on a cell edge (within 0.15 cell)
    for axis, origin, pitch in ((1, lat.x0, lat.px), (0, lat.y0, lat.py)):
        u = (_edges(dark, axis) - origin) / pitch
        assert np.abs(u - np.round(u)).max() < 0.15, (name, axis)
    # each cell's dark fraction, measured with PIL crops of its (rounded) pixel box
    im = Image.fromarray(dark.astype(np.uint8) * 255)
    h, w = dark.shape
    frac = np.zeros((cols, rows))
    for i in range(cols):
        for r in range(rows):
            box = (max(0, round(lat.x0 + i * lat.px)), max(0, round(lat.y0 + r * lat.py)),
                   min(w, round(lat.x0 + (i + 1) * lat.px)), min(h, round(lat.y0 + (r + 1) * lat.py)))
            frac[i, rows - 1 - r] = np.asarray(im.crop(box)).mean() / 255.0
    # no cell is left to chance: each is clearly dark or clearly light ...
    clear = (frac < 0.2) | (frac > 0.8)
    assert clear.mean() > 0.998, np.argwhere(~clear)
    # ... and the loaded grid says which
    m = load_image_map(path, shape=shape)
    np.testing.assert_array_equal(m.occupied[clear], frac[clear] > 0.5)


def test_stretching_the_simple_map_would_leave_cells_to_chance():
    """Why the lattice matters: stretched, ~160 cells of the Simple map are 40-60 % dark."""
    dark = _dark(data_path("maps", "simpleMap.jpg"))
    h, w = dark.shape
    cols, rows = 54, 52
    x = np.linspace(0, w, cols + 1).round().astype(int)
    y = np.linspace(0, h, rows + 1).round().astype(int)
    frac = np.array([[dark[y[r]:y[r + 1], x[i]:x[i + 1]].mean() for i in range(cols)] for r in range(rows)])
    assert ((frac > 0.4) & (frac < 0.6)).sum() > 100


def test_simple_map_wall_at_y12_is_a_clean_two_cell_bar():
    """The regression of the "+"-shaped notch: the wall at y = 12-14 m starts at x = 40 m (paper Fig. 2)."""
    occ = paper_scenario("simple").grid_map.occupied
    assert occ[40:52, 12:14].all()
    assert not occ[40:52, 11].any() and not occ[40:52, 14].any()
    assert not occ[39, 11:15].any()


def test_simple_map_walls_are_at_least_two_cells_thick():
    """As in the paper's Figure 2, every wall cell belongs to a 2 x 2 block of walls (no notches)."""
    occ = paper_scenario("simple").grid_map.occupied
    block = occ[:-1, :-1] & occ[1:, :-1] & occ[:-1, 1:] & occ[1:, 1:]
    covered = np.zeros_like(occ)
    for di in (0, 1):
        for dj in (0, 1):
            covered[di:di + block.shape[0], dj:dj + block.shape[1]] |= block
    assert (covered == occ).all(), np.argwhere(occ & ~covered)
