"""Phase tables (CSV): the file contract and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from egospeedup.errors import InputError
from egospeedup.phases import natural_key, read_phase_table, write_phase_table
from tests.helpers import write_csv


def test_read_by_index_any_row_order_and_offset_start(tmp_path):
    p = write_csv(
        tmp_path / "h.csv",
        """
demo,phase,start,end,comment
b,1,13,20,x
b,0,10,13,y
a,0,0,5,
a,1,5,9,
""",
    )
    t = read_phase_table(p)
    assert t.demos == ["b", "a"]
    assert t.num_phases == 2 and t.phase_names is None
    np.testing.assert_array_equal(t.boundaries["b"], [10, 13, 20])
    np.testing.assert_array_equal(t.lengths(), [[3, 7], [5, 4]])


def test_read_by_name_defines_schema_by_first_appearance(tmp_path):
    p = write_csv(
        tmp_path / "h.csv",
        """
demo,phase,start,end
a,reach,0,5
a,grab,5,9
b,grab,3,4
b,reach,1,3
""",
    )
    t = read_phase_table(p)
    assert t.phase_names == ("reach", "grab")
    np.testing.assert_array_equal(t.boundaries["b"], [1, 3, 4])


def test_round_trip(tmp_path):
    p = write_phase_table(tmp_path / "x.csv", {"d": [2, 4, 9]}, ["u", "v"])
    t = read_phase_table(p)
    assert t.phase_names == ("u", "v")
    np.testing.assert_array_equal(t.boundaries["d"], [2, 4, 9])


@pytest.mark.parametrize(
    ("text", "where", "match"),
    [
        ("demo,phase,start\na,0,0", "line 1", "missing column.*end"),
        ("demo,phase,start,end", "", "empty table"),
        ("demo,phase,start,end\na,0,0,4.5", "line 2", "integer frame"),
        ("demo,phase,start,end\na,0,0,x", "line 2", "integer frame"),
        ("demo,phase,start,end\na,0,3,3\na,1,3,5", "line 2", "zero or negative length"),
        ("demo,phase,start,end\na,0,0,5\na,1,4,8", "line 3", "overlaps"),
        ("demo,phase,start,end\na,0,0,5\na,1,6,8", "line 3", "gap"),
        ("demo,phase,start,end\na,0,0,5\na,0,5,8", "line 3", "twice"),
        ("demo,phase,start,end\na,0,0,5\na,1,5,8\nb,0,0,5", "line 4", "lacks phase"),
        ("demo,phase,start,end\na,-1,0,5", "line 2", ">= 0"),
        ("demo,phase,start,end\na,0,-2,5", "line 2", "start must be >= 0"),
    ],
)
def test_errors_name_file_line_and_expectation(tmp_path, text, where, match):
    p = write_csv(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=match) as exc:
        read_phase_table(p)
    assert exc.value.path == str(p)
    assert exc.value.where == where


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_phase_table(tmp_path / "nope.csv")


def test_natural_order():
    names = ["demo_10", "demo_2", "demo_1", "demo_0b"]
    assert sorted(names, key=natural_key) == ["demo_0b", "demo_1", "demo_2", "demo_10"]
