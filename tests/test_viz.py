"""The lessons' text tables."""

import math

import pytest

from q1course import viz


def test_table_aligns_columns_and_prints_nan_as_a_dash(capsys):
    viz.print_table([{"name": "a", "x": 1.234}, {"name": "bbb", "x": math.nan}])
    assert capsys.readouterr().out.splitlines() == [
        "name     x",
        "----  ----",
        "a     1.23",
        "bbb      -",
    ]


def test_a_newline_in_a_key_stacks_the_header_bottom_aligned(capsys):
    viz.print_table(
        [{"kp": 0.01, "rise\n(ms)": 267.0, "PM": 71.9}],
        float_format={"kp": ".3f", "rise\n(ms)": ".0f"},
    )
    assert capsys.readouterr().out.splitlines() == [
        "       rise       ",
        "   kp  (ms)     PM",
        "-----  ----  -----",
        "0.010   267  71.90",
    ]


def test_a_column_missing_from_a_row_is_named():
    with pytest.raises(ValueError, match="missing: \\['y'\\]"):
        viz.print_table([{"x": 1.0}, {"x": 2.0}], columns=["x", "y"])
