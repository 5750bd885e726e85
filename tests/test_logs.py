"""Progress reporting when stderr is a file or a pipe (a log of a long job run under nohup)."""

from __future__ import annotations

import pytest

from grasp_bench.errors import ConfigError
from grasp_bench.logs import progress


@pytest.fixture
def plain(monkeypatch):
    """Progress on (the suite turns it off), stderr captured: not a terminal."""
    monkeypatch.delenv("GRASP_BENCH_NO_PROGRESS", raising=False)
    return monkeypatch


def test_a_log_file_gets_one_plain_line_per_interval_with_count_and_share(plain, capsys):
    plain.setenv("GRASP_BENCH_PROGRESS_EVERY", "0")
    assert list(progress(range(4), desc="train stage 2", unit="epoch")) == [0, 1, 2, 3]
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4
    assert lines[0].startswith("train stage 2: 1/4 epoch (25 %), ")
    assert lines[-1].startswith("train stage 2: 4/4 epoch (100 %), ")
    assert all("\r" not in line for line in lines)
    assert "ETA" in lines[1]


def test_without_a_length_the_lines_count_items(plain, capsys):
    plain.setenv("GRASP_BENCH_PROGRESS_EVERY", "0")
    assert list(progress(iter("abc"), desc="verify")) == ["a", "b", "c"]
    assert capsys.readouterr().err.splitlines()[-1].startswith("verify: 3 it, ")


def test_a_short_job_writes_nothing_and_the_switch_silences_everything(plain, capsys):
    assert list(progress(range(100), desc="fast")) == list(range(100))  # default: 60 s
    assert capsys.readouterr().err == ""
    plain.setenv("GRASP_BENCH_PROGRESS_EVERY", "0")
    plain.setenv("GRASP_BENCH_NO_PROGRESS", "1")
    assert list(progress(range(3), desc="quiet")) == [0, 1, 2]
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("value", ["soon", "-1", "nan"])
def test_a_bad_interval_is_a_one_line_config_error(plain, value):
    plain.setenv("GRASP_BENCH_PROGRESS_EVERY", value)
    with pytest.raises(ConfigError, match="GRASP_BENCH_PROGRESS_EVERY") as err:
        list(progress(range(2)))
    assert "\n" not in str(err.value)
