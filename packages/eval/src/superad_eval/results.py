"""A pandas-free results table: named columns, rows of str / float values, CSV and Markdown output."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from superad_eval.atomic import write_text_atomic

Cell = str | float | int


@dataclass(frozen=True)
class ResultsTable:
    """Rows of values under `columns`; floats are written with 4 decimals, NaN as empty / 'n/a'."""

    columns: tuple[str, ...]
    """Column names, in order."""
    rows: tuple[tuple[Cell, ...], ...]
    """One tuple per row, aligned with `columns`."""

    def __post_init__(self) -> None:
        for i, r in enumerate(self.rows):
            if len(r) != len(self.columns):
                raise ValueError(f"ResultsTable: row {i} has {len(r)} cells for {len(self.columns)} columns")

    def column(self, name: str) -> list[Cell]:
        """All values of one column (KeyError naming it if absent)."""
        if name not in self.columns:
            raise KeyError(f"ResultsTable: no column {name!r}; have {list(self.columns)}")
        k = self.columns.index(name)
        return [r[k] for r in self.rows]

    @staticmethod
    def _fmt(v: Cell, nan: str) -> str:
        if isinstance(v, float):
            return nan if math.isnan(v) else f"{v:.4f}"
        return str(v)

    def to_csv(self, path: str | Path | None = None) -> str:
        """CSV text (full float precision); also written to `path` if given."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow(
                [
                    "" if isinstance(v, float) and math.isnan(v) else (repr(v) if isinstance(v, float) else v)
                    for v in r
                ]
            )
        text = buf.getvalue()
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(path, text)
        return text

    def to_markdown(self, path: str | Path | None = None) -> str:
        """A GitHub Markdown table (4 decimals); also written to `path` if given."""
        lines = ["| " + " | ".join(self.columns) + " |", "|" + "|".join("---" for _ in self.columns) + "|"]
        lines += ["| " + " | ".join(self._fmt(v, "n/a") for v in r) + " |" for r in self.rows]
        text = "\n".join(lines) + "\n"
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(path, text)
        return text

    def to_text(self) -> str:
        """Aligned plain text for terminals."""
        cells = [list(self.columns)] + [[self._fmt(v, "n/a") for v in r] for r in self.rows]
        widths = [max(len(c[k]) for c in cells) for k in range(len(self.columns))]
        return "\n".join("  ".join(c[k].rjust(widths[k]) for k in range(len(widths))) for c in cells) + "\n"

    @classmethod
    def read_csv(cls, path: str | Path) -> ResultsTable:
        """Read a table written by `to_csv`; numeric cells become floats, empty cells NaN."""
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        if not rows:
            raise ValueError(f"{path}: empty results file")

        def parse(v: str) -> Cell:
            if v == "":
                return float("nan")
            try:
                return float(v)
            except ValueError:
                return v

        return cls(tuple(rows[0]), tuple(tuple(parse(v) for v in r) for r in rows[1:]))


def stack_rows(columns: Sequence[str], rows: Sequence[dict[str, Cell]]) -> ResultsTable:
    """A table from dict rows (missing keys become NaN)."""
    return ResultsTable(tuple(columns), tuple(tuple(r.get(c, float("nan")) for c in columns) for r in rows))
