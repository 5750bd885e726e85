"""Files written whole or not at all."""

from __future__ import annotations

from grasp_bench.files import file_sha256, write_atomic


def test_write_atomic_leaves_no_part(tmp_path):
    digest = write_atomic(tmp_path / "a" / "b.txt", "hello")
    assert (tmp_path / "a" / "b.txt").read_text() == "hello"
    assert not list(tmp_path.rglob("*.part"))
    assert digest == file_sha256(tmp_path / "a" / "b.txt")


def test_json_text_writes_an_undefined_figure_as_null():
    """RFC 8259 has no NaN: a report's undefined figure is null, and strict readers read it."""
    import json
    import math

    from grasp_bench.files import json_text

    text = json_text({"auc": math.nan, "rows": [math.inf, 1.5, {"x": -math.inf}], "n": 3})

    def strict(name: str) -> None:
        raise ValueError(name)

    assert json.loads(text, parse_constant=strict) == {"auc": None, "rows": [None, 1.5,
                                                                             {"x": None}], "n": 3}


def test_pipes_devices_and_huge_inputs_are_refused_before_reading(tmp_path):
    """A FIFO or /dev/zero as a preset, registry, score or checkpoint would block or read
    for ever: each is refused in one line, exit 2, before a byte is read; so is a text input
    past its size cap."""
    import os

    import pytest
    from click.testing import CliRunner

    from grasp_bench.cli import main
    from grasp_bench.config import load_toml
    from grasp_bench.errors import ConfigError, GraspBenchError
    from grasp_bench.files import read_bytes_capped

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for target in (fifo, "/dev/zero"):
        with pytest.raises(ConfigError, match="not a regular file"):
            load_toml(target)
        r = CliRunner().invoke(main, ["generate", "--preset", str(target), "--out-dir",
                                      str(tmp_path / "o")])
        assert r.exit_code == 2 and "not a regular file" in r.output, r.output
        r = CliRunner().invoke(main, ["download", "x", "--registry", str(target)])
        assert r.exit_code == 2 and "not a regular file" in r.output, r.output
        r = CliRunner().invoke(main, ["compare", str(target), str(target)])
        assert r.exit_code == 2 and r.output.count("\n") == 1, r.output
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * 2000)
    with pytest.raises(GraspBenchError, match="larger than 1,000 bytes"):
        read_bytes_capped(big, limit=1000)
