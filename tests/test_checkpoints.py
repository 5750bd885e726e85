"""Checkpoints as artefacts: a leaderboard entry names each seed's checkpoint by its sha256,
``release`` publishes a checkpoint as ``NAME-vVERSION.pt`` with its registry entry, and
``download`` fetches it (here from a mirror on 127.0.0.1) so that the row is re-predicted bit
for bit without training again."""

from __future__ import annotations

import functools
import json
import threading
from collections.abc import Iterator
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from click.testing import CliRunner

pytest.importorskip("torch")

from baselines.graspcaps.train import run
from grasp_bench.cli import main
from grasp_bench.config import tomllib
from grasp_bench.errors import DownloadError, SchemaError
from grasp_bench.files import file_sha256
from grasp_bench.publishing.download import download
from grasp_bench.publishing.registry import load_registry
from grasp_bench.scoring.evaluate import Evaluator
from grasp_bench.scoring.leaderboard import make_entry, validate_entry


@pytest.fixture()
def mirror(tmp_path) -> Iterator[tuple[str, Path]]:
    """A folder served over HTTP on 127.0.0.1: (base URL, folder)."""
    folder = tmp_path / "mirror"
    folder.mkdir()
    handler = functools.partial(SimpleHTTPRequestHandler, directory=str(folder))
    handler.log_message = lambda *a: None  # type: ignore[attr-defined]
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02},
                              daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", folder
    finally:
        httpd.shutdown()
        httpd.server_close()


def _entry(score: dict, **kw) -> dict:
    return make_entry([score], seeds=[0], parameters=10, command="grasp-bench baseline ...",
                      **kw)


def test_an_entry_names_the_checkpoint_that_re_predicts_it_bit_for_bit(briefly_trained,
                                                                       tiny_dataset, tmp_path,
                                                                       mirror):
    path, _ = tiny_dataset
    first = briefly_trained["graspcaps"]
    ckpt = Path(first["checkpoint"])
    assert first["checkpoint_sha256"] == file_sha256(ckpt)
    score = Evaluator(path, "train").score(first["predictions"], physics=False)
    assert score["checkpoint_sha256"] == file_sha256(ckpt)
    entry = _entry(score)
    assert entry["checkpoint_sha256"] == [file_sha256(ckpt)]

    # Released into the mirror, listed in a registry, downloaded and verified.
    base, folder = mirror
    r = CliRunner().invoke(main, ["release", str(ckpt), "--out-dir", str(folder)])
    assert r.exit_code == 0, r.output
    table = tomllib.loads(r.stdout)
    (spec, published), = table["checkpoints"].items()
    assert published["sha256"] == entry["checkpoint_sha256"][0]
    assert published["model"] == "graspcaps" and published["regenerate"].startswith(
        "grasp-bench baseline graspcaps --preset brief")
    published["mirrors"] = [base]
    import tomli_w

    registry = tmp_path / "registry.toml"
    registry.write_text(tomli_w.dumps(table))
    got = download(spec, tmp_path / "downloaded", registry=registry, progress=False)
    assert got.suffix == ".pt" and file_sha256(got) == entry["checkpoint_sha256"][0]

    # Re-predicted from the downloaded checkpoint: the entry's predictions, to the byte.
    again = run("graspcaps", briefly_trained.preset, path, tmp_path / "again", checkpoint=got,
                split="train")
    assert file_sha256(again["predictions"]) == entry["predictions_sha256"][0]
    assert again["checkpoint_sha256"] == entry["checkpoint_sha256"][0]

    # A checkpoint given that is not the one recorded is refused; so is a malformed sha256.
    with pytest.raises(SchemaError, match="predicted from checkpoint"):
        _entry(score, checkpoints=["0" * 64])
    with pytest.raises(SchemaError, match="checkpoint_sha256"):
        validate_entry({**entry, "checkpoint_sha256": ["nope"]})
    with pytest.raises(SchemaError, match="one sha256"):
        validate_entry({**entry, "checkpoint_sha256": [entry["checkpoint_sha256"][0]] * 2})
    # A seed whose checkpoint was not kept is "" beside the others; not every seed.
    two = {**entry, "seeds": [0, 1], "predictions_sha256": entry["predictions_sha256"] * 2,
           "metrics": {k: {**v, "n": 2} if isinstance(v, dict) and "n" in v else v
                       for k, v in entry["metrics"].items()}}
    with pytest.raises(SchemaError, match="one sha256"):
        validate_entry({**two, "checkpoint_sha256": ["", ""]})


def test_leaderboard_add_takes_a_checkpoint_where_the_score_names_none(tiny_dataset,
                                                                       tmp_path):
    """A score whose predictions record no checkpoint gets one by --checkpoint, one a seed."""
    from grasp_bench.scoring.references import reference_predictions

    path, _ = tiny_dataset
    pred = reference_predictions("random", path, "train", tmp_path / "random.h5")
    score = Evaluator(path, "train").score(pred, physics=False)
    assert score["checkpoint_sha256"] is None
    ckpt = tmp_path / "m.pt"
    ckpt.write_bytes(b"PK\x03\x04 not really a checkpoint, only bytes to hash")
    scores = tmp_path / "s.json"
    scores.write_text(json.dumps({**score, "model": "mine"}))
    entries = tmp_path / "leaderboard" / "entries"
    entries.mkdir(parents=True)
    args = ["leaderboard", "--entries", str(entries), "add", str(scores), "--seeds", "0",
            "--parameters", "5", "--command", "train mine"]
    r = CliRunner().invoke(main, [*args, "--checkpoint", str(ckpt)])
    assert r.exit_code == 0, r.output
    written = json.loads(next(entries.glob("*.json")).read_text())
    assert written["checkpoint_sha256"] == [file_sha256(ckpt)]
    r = CliRunner().invoke(main, [*args, "--checkpoint", str(ckpt), "--checkpoint", str(ckpt)])
    assert r.exit_code == 2 and "one checkpoint per seed" in r.output


def test_an_unhosted_checkpoint_says_how_to_train_it_and_bad_files_are_one_line(tmp_path):
    sha = "a" * 64
    registry = tmp_path / "registry.toml"
    registry.write_text(
        '[checkpoints."mine-seed0@1.0.0"]\nmodel = "ablated"\n'
        'trained_on = "grasp_bench-tiny@0.1.0"\n'
        f'dataset_content_hash = "{sha}"\nsha256 = "{sha}"\nmirrors = []\n'
        'regenerate = "grasp-bench baseline ablated --preset tiny --seed 0"\n')
    entry = load_registry(registry).resolve("mine-seed0")
    assert entry.kind == "checkpoint" and entry.sha256 == sha
    with pytest.raises(DownloadError, match=r"not hosted yet.*grasp-bench baseline ablated"):
        download("mine-seed0", tmp_path / "d", registry=registry, progress=False)
    bad = registry.read_text().replace(f'sha256 = "{sha}"', 'sha256 = "x"')
    registry.write_text(bad)
    r = CliRunner().invoke(main, ["download", "mine-seed0", "--registry", str(registry),
                                  "--out-dir", str(tmp_path / "d")])
    assert r.exit_code == 2 and "64 lower-case hex" in r.output
    # A zip that is not a checkpoint, released: one line, exit 2, nothing written.
    fake = tmp_path / "fake.pt"
    fake.write_bytes(b"PK\x03\x04" + bytes(200))
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["release", str(fake), "--out-dir", str(out)])
    assert r.exit_code == 2 and "not a checkpoint" in r.output and len(
        r.output.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())
