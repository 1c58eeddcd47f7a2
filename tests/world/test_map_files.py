"""Map files are checked before they are read (issue 28, R7), and map values from code are checked too."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from tlnav_lib.errors import MapError, ScenarioError
from tlnav_lib.io.scenario_toml import load_scenario
from tlnav_lib.world.files import MAX_MAP_FILE_BYTES
from tlnav_lib.world.maps import GridMap, load_image_map, load_movingai_map, load_text_map, parse_text_map

LOADERS = {"grid": load_text_map, "movingai": load_movingai_map, "image": load_image_map}


def _scenario(tmp_path, kind, target):
    p = tmp_path / "s.toml"
    p.write_text(f'[map]\n{kind} = "{target}"\n[start]\nposition = [0.5, 0.5]\n[regions]\na = [1.0, 2.0, 1.0, 2.0]\n'
                 '[spec]\nltl = "F a"\n')
    return p


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_devices_fifos_and_oversized_files_are_refused_before_reading(tmp_path, kind):
    # /dev/zero was read whole (5.4 GB in 18 s) and a FIFO blocked forever: a map file must be a regular
    # file of at most MAX_MAP_FILE_BYTES, checked with stat before it is opened.
    fifo = tmp_path / "pipe.map"
    os.mkfifo(fifo)
    big = tmp_path / "big.map"
    with big.open("wb") as f:  # sparse: no disk used
        f.truncate(MAX_MAP_FILE_BYTES + 1)
    cases = [(fifo, "FIFO"), (big, f"more than the limit of {MAX_MAP_FILE_BYTES:,}"), (tmp_path, "directory")]
    if os.path.exists("/dev/zero"):
        cases.append(("/dev/zero", "device"))
    for target, words in cases:
        with pytest.raises(MapError, match=f"not a regular file|{words}") as info:
            LOADERS[kind](target)
        assert words in str(info.value)
        with pytest.raises(ScenarioError, match=words):  # and through the scenario reader, naming the file
            load_scenario(_scenario(tmp_path, kind, target))


def test_map_values_from_code_get_map_errors():
    gm = GridMap(np.zeros((4, 3), bool), 1.0)
    for x, y in [(math.inf, 1.0), (1.0, -math.inf), (math.nan, 0.5), (10**400, 1.0), ("a", 1.0), (None, 1.0)]:
        with pytest.raises(MapError):
            gm.cell_of(x, y)
    assert gm.cell_of(3.5, 2.5) == (3, 2)
    for text in (None, 42, b"..#"):
        with pytest.raises(MapError, match="must be a string"):
            parse_text_map(text)
