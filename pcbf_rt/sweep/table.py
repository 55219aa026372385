"""The sweep's table on disk: a journal while running, Parquet and CSV when compacted.

Every finished case is appended to ``cases.jsonl`` at once (one JSON object a line, flushed),
so an interrupted sweep loses at most the cases in flight; a line cut short by a kill is
ignored when read. :meth:`CaseTable.compact` merges the journal into ``cases.parquet`` and
``cases.csv``, each written to a temporary file and renamed over the old one (atomic on
POSIX), so a reader always sees a whole table. A case appears once: rows are keyed by the
case key, a later row of the same key replaces an earlier one.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

PARQUET = "cases.parquet"
CSV = "cases.csv"
JOURNAL = "cases.jsonl"
FIRST = ("case", "key")
"""Columns that come first; the varied keys follow, then the results."""


class CaseTable:
    """The table of one sweep folder.

    Attributes:
        folder: The output folder.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._journal: IO[str] | None = None

    @property
    def parquet(self) -> Path:
        """``cases.parquet``."""
        return self.folder / PARQUET

    @property
    def journal(self) -> Path:
        """``cases.jsonl``."""
        return self.folder / JOURNAL

    def exists(self) -> bool:
        """Whether the folder holds a table or a journal."""
        return self.parquet.exists() or self.journal.exists()

    def rows(self) -> list[dict[str, Any]]:
        """Every row (table, then journal), one per key, sorted by case index."""
        by_key: dict[str, dict[str, Any]] = {}
        if self.parquet.exists():
            import pyarrow.parquet as pq

            for row in pq.read_table(self.parquet).to_pylist():
                by_key[row["key"]] = {k: v for k, v in row.items() if v is not None}
        for row in self._journal_rows():
            by_key[row["key"]] = row
        return sorted(by_key.values(), key=lambda r: (r["case"], r["key"]))

    def _journal_rows(self) -> Iterable[dict[str, Any]]:
        if not self.journal.exists():
            return []
        out = []
        with self.journal.open(encoding="utf-8") as fh:
            for line in fh:
                if not line.endswith("\n"):
                    break  # cut short by a kill: that case was still in flight
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(row, dict) and "key" in row and "case" in row:
                    out.append(row)
        return out

    def append(self, row: dict[str, Any]) -> None:
        """Append one finished case to the journal (flushed before returning)."""
        if self._journal is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._journal = self.journal.open("a", encoding="utf-8")
        self._journal.write(json.dumps(row, ensure_ascii=False, allow_nan=True) + "\n")
        self._journal.flush()

    def close(self) -> None:
        """Close the journal."""
        if self._journal is not None:
            self._journal.close()
            self._journal = None

    def compact(self, order: Iterable[str] = ()) -> list[dict[str, Any]]:
        """Write every row to Parquet and CSV (atomically), then empty the journal.

        Args:
            order: Column names to put right after :data:`FIRST` (the varied keys).

        Returns:
            The rows written.
        """
        import pyarrow.csv as pcsv
        import pyarrow.parquet as pq

        self.close()
        rows = self.rows()
        table = arrow_table(rows, order)
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = self.folder / f".{PARQUET}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.parquet)
        tmp_csv = self.folder / f".{CSV}.tmp"
        pcsv.write_csv(table, tmp_csv)
        os.replace(tmp_csv, self.folder / CSV)
        if self.journal.exists():
            self.journal.unlink()
        return rows


def _column(values: list[Any]) -> Any:
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, pa.bool_())
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.array(values, pa.int64())
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    if all(isinstance(v, str) for v in present):
        return pa.array(values, pa.string())
    return pa.array([None if v is None else json.dumps(v) for v in values], pa.string())


def arrow_table(rows: list[dict[str, Any]], order: Iterable[str] = ()) -> Any:
    """Rows as a pyarrow table: one column per key seen, missing cells null.

    A column whose values are all integers is int64, all numbers float64 (NaN kept), all
    booleans bool, all strings string; a column of mixed kinds holds each value's JSON.
    """
    import pyarrow as pa

    names: dict[str, None] = dict.fromkeys([*FIRST, *order])
    for row in rows:
        names.update(dict.fromkeys(row))
    columns = {n: _column([row.get(n) for row in rows]) for n in names}
    return pa.table(columns)


def finite(value: Any) -> float | None:
    """A float cell as a number (None for a missing or non-finite one)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None
