"""The readers of a run's growing files (the live Foxglove stream's and the ROS 2 bridge's):
going on from a file's present end gives what reading everything there first gives."""

from __future__ import annotations

import pytest

from axebot.foxglove_stream import READ_BLOCK, CsvTable, TextLines


@pytest.mark.parametrize("rows", [0, 3, 5000])           # 5000 rows: the end is past one read block
@pytest.mark.parametrize("partial", ["", "7,8"])         # a last line being written, or none
def test_skipping_to_the_end_is_reading_everything_there(tmp_path, rows, partial):
    path = tmp_path / "table.csv"
    path.write_text("t_ns,x\n" + "".join(f"{k},{k / 3!r}\n" for k in range(rows)) + partial)
    assert rows < 5000 or path.stat().st_size > READ_BLOCK
    read, skipped = CsvTable(path), CsvTable(path)
    read.rows()
    skipped.skip_to_end()
    with path.open("a") as out:
        out.write("9\n10,11\n")
    assert skipped.rows(final=True) == read.rows(final=True)
    assert skipped.columns == read.columns == ["t_ns", "x"]

    lines_read, lines_skipped = TextLines(path), TextLines(path)
    lines_read.read()
    lines_skipped.skip_to_end()
    with path.open("a") as out:
        out.write("12,13")
    assert lines_skipped.read(final=True) == lines_read.read(final=True)


def test_a_table_whose_header_is_still_being_written_is_read_from_its_start(tmp_path):
    path = tmp_path / "table.csv"
    path.write_text("t_n")
    table = CsvTable(path)
    table.skip_to_end()
    with path.open("a") as out:
        out.write("s,x\n1,2\n")
    assert table.rows() == [{"t_ns": 1.0, "x": 2.0}]
    missing = CsvTable(tmp_path / "none.csv")
    missing.skip_to_end()
    assert missing.rows() == []
