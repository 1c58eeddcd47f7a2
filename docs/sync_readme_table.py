"""Write the committed ``figures/table1.md`` into README.md between its Table 1 markers.

``tlnav reproduce`` regenerates ``figures/table1.md``; run this afterwards so that the README shows
the same table (``tests/apps/test_docs.py`` fails while they differ)::

    python docs/sync_readme_table.py          # rewrite the README block
    python docs/sync_readme_table.py --check  # exit 1 if the README's table is not the file's
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- table1:begin (generated from figures/table1.md: python docs/sync_readme_table.py) -->"
END = "<!-- table1:end -->"


def split(readme: str) -> tuple[str, str, str]:
    """(text before the block, the block's table, text after it); ValueError without both markers."""
    if readme.count(BEGIN) != 1 or readme.count(END) != 1 or readme.index(BEGIN) > readme.index(END):
        raise ValueError(f"README.md needs exactly one {BEGIN!r} followed by one {END!r}")
    head, rest = readme.split(BEGIN)
    block, tail = rest.split(END)
    return head, block.strip("\n"), tail


def synced(readme: str, table: str) -> str:
    """``readme`` with the block between the markers replaced by ``table``."""
    head, _, tail = split(readme)
    return f"{head}{BEGIN}\n{table.strip()}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only say whether the README is up to date")
    args = ap.parse_args(argv)
    readme_path, table_path = ROOT / "README.md", ROOT / "figures" / "table1.md"
    readme, table = readme_path.read_text(encoding="utf-8"), table_path.read_text(encoding="utf-8")
    new = synced(readme, table)
    if new == readme:
        return 0
    if args.check:
        sys.stderr.write("README.md's Table 1 differs from figures/table1.md: run python docs/sync_readme_table.py\n")
        return 1
    readme_path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
