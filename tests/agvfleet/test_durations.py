"""The one duration syntax of the command line."""

from __future__ import annotations

import argparse

import pytest

from agvfleet.commands.durations import duration_arg, format_duration, parse_duration


@pytest.mark.parametrize(("text", "seconds"), [
    ("600", 600.0), ("600s", 600.0), ("10m", 600.0), ("8h", 28800.0), ("1h30m", 5400.0),
    ("1.5h", 5400.0), ("250ms", 0.25), ("2d", 172800.0), (" 10M ", 600.0), ("0.5", 0.5),
])
def test_durations_read_as_seconds(text: str, seconds: float) -> None:
    assert parse_duration(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["", "m", "10x", "10 m", "30m1h", "1h1h", "-5s", "0", "nan",
                                  "inf", "5s3"])
def test_a_bad_duration_is_refused_with_the_accepted_forms(text: str) -> None:
    with pytest.raises(ValueError, match=r"e\.g\. 600s"):
        parse_duration(text)


def test_argparse_gets_a_one_line_error() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=duration_arg)
    assert parser.parse_args(["--duration", "10m"]).duration == 600.0
    with pytest.raises(SystemExit):
        parser.parse_args(["--duration", "ten minutes"])


@pytest.mark.parametrize("seconds", [600.0, 5400.0, 28800.0, 0.25, 90061.5, 45.0])
def test_formatted_durations_read_back(seconds: float) -> None:
    assert parse_duration(format_duration(seconds)) == pytest.approx(seconds)
