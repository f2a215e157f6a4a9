"""No module of morphofold/ over 600 lines: a module that grows past it holds more than one
responsibility and is split."""

from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "morphofold"
MAX_LINES = 600


def _line_count(path: Path) -> int:
    with path.open(encoding="utf-8") as fh:
        return sum(1 for _ in fh)


def test_the_line_count_counts_every_line(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("a = 1\n\n# comment\nb = 2", encoding="utf-8")  # the last line has no newline
    assert _line_count(sample) == 4


def test_no_module_of_the_package_is_over_600_lines():
    modules = sorted(PACKAGE.rglob("*.py"))
    assert len(modules) > 100  # the whole package is scanned, not an empty folder
    too_long = {str(p.relative_to(PACKAGE.parent)): n for p in modules if (n := _line_count(p)) > MAX_LINES}
    assert not too_long, f"modules over {MAX_LINES} lines (split them by responsibility): {too_long}"
