"""The sweep table: journal lines, compaction to Parquet and CSV, one row per case key."""

from __future__ import annotations

import pyarrow.csv as pcsv
import pyarrow.parquet as pq

from pcbf_rt.sweep.table import CaseTable, arrow_table


def test_a_line_cut_short_by_a_kill_is_ignored_and_later_rows_replace_earlier(tmp_path) -> None:
    t = CaseTable(tmp_path)
    t.append({"case": 1, "key": "b", "min_h": 0.5})
    t.append({"case": 0, "key": "a", "min_h": 0.1})
    t.append({"case": 0, "key": "a", "min_h": 0.2})
    t.close()
    with t.journal.open("a") as fh:
        fh.write('{"case": 2, "key": "c", "min')  # a kill during the write
    rows = t.rows()
    assert [(r["key"], r["min_h"]) for r in rows] == [("a", 0.2), ("b", 0.5)]
    written = t.compact(["min_h"])
    assert not t.journal.exists() and len(written) == 2
    table = pq.read_table(tmp_path / "cases.parquet")
    assert table.column_names[:3] == ["case", "key", "min_h"]
    assert table.column("key").to_pylist() == ["a", "b"]
    assert pcsv.read_csv(tmp_path / "cases.csv").num_rows == 2
    assert not list(tmp_path.glob(".*.tmp"))  # written beside, then renamed over
    t.append({"case": 3, "key": "d", "min_h": None})
    t.close()
    assert [r["key"] for r in CaseTable(tmp_path).rows()] == ["a", "b", "d"]


def test_columns_get_one_type_each() -> None:
    rows = [{"case": 0, "key": "a", "x": 1, "y": 1, "z": "s", "w": True},
            {"case": 1, "key": "b", "x": 2, "y": 2.5, "z": 3, "w": None}]
    t = arrow_table(rows)
    types = {f.name: str(f.type) for f in t.schema}
    assert types == {"case": "int64", "key": "string", "x": "int64", "y": "double",
                     "z": "string", "w": "bool"}
    assert t.column("z").to_pylist() == ['"s"', "3"]  # mixed kinds: each value's JSON
    assert t.column("y").to_pylist() == [1.0, 2.5]
