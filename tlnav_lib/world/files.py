"""Input files read safely: a regular file, of at most a given size, checked before it is opened.

The map loaders (:mod:`tlnav_lib.world.maps`: text grids, MovingAI maps, images) and the scenario
reader (:mod:`tlnav_lib.io.scenario_toml`) read their files through here, so a device such as
``/dev/zero`` or a FIFO (whose ``open`` blocks) is refused at once, and no file is read past its
limit (:data:`~tlnav_lib.world.files.MAX_MAP_FILE_BYTES` for maps).

Examples
--------
>>> MAX_MAP_FILE_BYTES
200000000
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import MapError

__all__ = ["MAX_MAP_FILE_BYTES", "check_map_file", "read_limited_text"]

#: Largest map file (text grid, MovingAI map or image) read, bytes: 4 bytes per cell of
#: :data:`~tlnav_lib.world.maps.MAX_CELLS` (200 MB), room for a text grid of that many cells with its line ends or an
#: uncompressed 8-bit RGBA image of that many pixels. Checked before the file is opened.
MAX_MAP_FILE_BYTES = 4 * 50_000_000


def check_map_file(path: str | Path, limit: int = MAX_MAP_FILE_BYTES, what: str = "map file") -> Path:
    """``path`` as a Path if it is an existing regular file of at most ``limit`` bytes, else MapError.

    Checked with ``stat`` before anything opens the file: a device (``/dev/zero``), a FIFO (whose
    ``open`` would block) or a directory is refused at once, and so is a file larger than the limit.

    Parameters
    ----------
    path : path-like
        The file.
    limit : int
        Most bytes allowed (default :data:`~tlnav_lib.world.files.MAX_MAP_FILE_BYTES`).
    what : str
        What the file is, for the messages ("map file", "scenario file").
    """
    if path is None or not isinstance(path, (str, os.PathLike)):
        raise MapError(f"{what}: expected a file path, got {path!r}")
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise MapError(f"{path}: {what} not found") from None
    except (OSError, ValueError) as exc:
        raise MapError(f"{path}: cannot read {what} ({exc})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise MapError(f"{path}: the {what} is {kind}, not a regular file")
    if st.st_size > limit:
        raise MapError(f"{path}: the {what} has {st.st_size:,} bytes, more than the limit of {limit:,}")
    return path


def read_limited_text(path: str | Path, limit: int = MAX_MAP_FILE_BYTES, what: str = "map file") -> str:
    """The UTF-8 text of ``path`` after :func:`check_map_file`, reading at most ``limit`` bytes.

    A file that grows past the limit while it is read (or reports size 0, as ``/proc`` files do)
    is refused too: no more than ``limit + 1`` bytes are ever read.

    Parameters
    ----------
    path : path-like
        The file.
    limit : int
        Most bytes allowed.
    what : str
        What the file is, for the messages.
    """
    path = check_map_file(path, limit, what)
    try:
        with path.open("rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise MapError(f"{path}: cannot read {what} ({exc})") from None
    if len(data) > limit:
        raise MapError(f"{path}: the {what} has more than the limit of {limit:,} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{path}: cannot read {what} ({exc})") from None
