"""The front page: short, its Python example runs and prints what it says, and its results
table is the kept sweep's (``results/sweep/results.md``), cell for cell."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()


def test_the_readme_is_short():
    assert len(README.splitlines()) <= 200


def test_the_readme_example_runs_and_prints_what_the_readme_says():
    example = re.search(r"```python\n(.*?)```", README, flags=re.S).group(1)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(example, "README.md", "exec"), {"__name__": "readme_example"})
    first, second = printed.getvalue().splitlines()
    assert f"It prints `{first}`" in README
    assert len(eval(second)) == 10  # the ten reward terms


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def _table(text: str, header: str) -> tuple[list[str], list[list[str]]]:
    """The header and rows of the first table in ``text`` whose header line starts with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append(_cells(line))
    return _cells(lines[start]), rows


def test_the_readme_results_table_is_the_kept_sweeps():
    kept_header, kept_rows = _table((REPO / "results" / "sweep" / "results.md").read_text(), "| scenario |")
    kept = {row[0]: dict(zip(kept_header, row)) for row in kept_rows if row[1] == "baseline"}
    header, rows = _table(README, "| scenario | success, IQM")
    assert [row[0] for row in rows] == sorted(kept) == [str(n) for n in range(1, 7)]
    for row in rows:
        for column, cell in zip(header[1:], row[1:]):
            assert kept[row[0]][column] == cell, f"scenario {row[0]}, {column}"
