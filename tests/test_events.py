"""BIDS events.tsv reading and writing."""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from nirsflow.errors import UserError
from nirsflow.io import read_events, write_events


def test_read_bids_events_with_na_and_extra_columns(tmp_path, caplog):
    path = tmp_path / "sub-01_task-teleop_events.tsv"
    path.write_text(
        "onset\tduration\ttrial_type\trun\tresponse_time\n"
        "1.5\t10\texocentric/0.5\t1\tn/a\n"
        "20.25\tn/a\tbaseline\t1\t0.8\n",
        encoding="utf-8",
    )
    with caplog.at_level(logging.WARNING):
        df = read_events(path)
    assert "taken as 0" in caplog.text
    assert list(df.columns) == ["onset", "duration", "trial_type", "run", "response_time"]
    assert_allclose(df["onset"], [1.5, 20.25])
    assert_allclose(df["duration"], [10.0, 0.0])
    assert list(df["trial_type"]) == ["exocentric/0.5", "baseline"]
    assert np.isnan(df["response_time"][0])


def test_write_then_read_round_trip(tmp_path):
    df = pd.DataFrame(
        {"trial_type": ["b", "a"], "onset": [30.125, 2.0], "duration": [5.0, 7.5], "value": [np.nan, 3.0]}
    )
    path = tmp_path / "deep" / "events.tsv"
    write_events(df, path)
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "onset\tduration\ttrial_type\tvalue"
    assert "n/a" in text and "\r" not in text
    back = read_events(path)
    assert list(back["trial_type"]) == ["a", "b"]  # sorted by onset
    assert_allclose(back["onset"], [2.0, 30.125])
    assert not list(tmp_path.joinpath("deep").glob(".events.tsv.*"))  # no temporary left


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("", "empty"),
        ("onset\tduration\n1\t2\n", "lacks column"),
        ("onset\tduration\ttrial_type\nx\t2\ta\n", "onset missing or not a number on line 2"),
        ("onset\tduration\ttrial_type\n1\tlong\ta\n", "duration not a number"),
        ("onset\tduration\ttrial_type\n1\t-2\ta\n", "negative duration"),
        ("onset\tduration\ttrial_type\n1\t2\tn/a\n", "trial_type missing"),
    ],
)
def test_bad_events_are_one_line_user_errors(tmp_path, content, match):
    path = tmp_path / "events.tsv"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(UserError, match=match) as info:
        read_events(path)
    assert "\n" not in info.value.one_line() and str(path) in info.value.one_line()


def test_missing_file_and_write_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        read_events(tmp_path / "nope.tsv")
    with pytest.raises(UserError, match="lack column"):
        write_events(pd.DataFrame({"onset": [1.0]}), tmp_path / "e.tsv")
    assert not (tmp_path / "e.tsv").exists()
