"""release: a deterministic archive with its card, a registry entry that loads, and the
archive served from 127.0.0.1 back through download."""

from __future__ import annotations

import hashlib
import json
import shutil
import tarfile
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.config import config_hash
from grasp_bench.data import h5io
from grasp_bench.data.recipe import load_generate_config, resolve
from grasp_bench.data.schema import FORMAT, SCHEMA_VERSION, empty_arrays
from grasp_bench.data.summary import info
from grasp_bench.errors import ChecksumError, GraspBenchError
from grasp_bench.publishing.download import download
from grasp_bench.publishing.registry import load_registry
from grasp_bench.publishing.release import CARD_NAME, release


def _dataset(path: Path, name: str = "grasp_bench-tiny", version: str = "0.1.0",
             preset: str = "tiny") -> Path:
    """A small valid dataset file (2 objects, 4 clouds, 3 grasps; zeros elsewhere), its
    recorded config that of ``preset``. Milliseconds, unlike a generated one."""
    arrays = empty_arrays()
    rows = {"objects": 2, "mesh_vertices": 3, "mesh_faces": 1, "clouds": 4, "grasps": 3}
    for g, n in rows.items():
        arrays[g] = {k: np.zeros((n, *a.shape[1:]), a.dtype) for k, a in arrays[g].items()}
    arrays["objects"]["name"][:] = [b"bowl_01", b"box_01"]
    arrays["objects"]["class_id"][:] = [0, 3]
    arrays["clouds"]["object_id"][:] = [0, 0, 1, 1]
    arrays["clouds"]["class_id"][:] = [0, 0, 3, 3]
    arrays["clouds"]["split"][:] = [b"train", b"test", b"train", b"test"]
    arrays["clouds"]["grasping"][:] = [True, False, False, False]
    arrays["clouds"]["grasp_count"][:] = [3, 0, 0, 0]
    arrays["grasps"]["physics"][:] = -1
    res = resolve(load_generate_config(preset))
    cfg = json.loads(res.as_json())
    attrs = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "dataset_name": name,
             "dataset_version": version, "grasp_bench_version": "0.1.0",
             "git_revision": "0" * 40, "config_json": res.as_json(),
             "config_hash": config_hash(cfg), "master_seed": 2023,
             "classes_json": json.dumps(["bowl"]), "collision_mesh": "true"}
    return h5io.write(path, arrays, attrs)


@pytest.fixture()
def dataset(tmp_path) -> Path:
    return _dataset(tmp_path / "src" / "grasp_bench-tiny-v0.1.0.h5")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_archive_holds_the_file_and_its_card_deterministically(dataset, tmp_path):
    archive, entry = release(dataset, tmp_path / "out")
    assert archive == tmp_path / "out" / "grasp_bench-tiny-v0.1.0.tar.gz"
    with tarfile.open(archive) as tar:
        members = tar.getmembers()
        assert [m.name for m in members] == [
            "grasp_bench-tiny-v0.1.0", f"grasp_bench-tiny-v0.1.0/{CARD_NAME}",
            "grasp_bench-tiny-v0.1.0/grasp_bench-tiny-v0.1.0.h5"]
        assert all(m.mtime == 0 and m.uid == m.gid == 0 and not m.uname for m in members)
        h5 = tar.extractfile(members[2])
        assert h5 is not None and h5.read() == dataset.read_bytes()
    raw = archive.read_bytes()
    assert raw[:2] == b"\x1f\x8b" and raw[4:8] == b"\0\0\0\0" and not raw[3] & 0x08  # no
    # time and no file name in the gzip header
    # Same bytes in, same archive out: from another folder, under another file name, later.
    copy = tmp_path / "elsewhere" / "renamed.h5"
    copy.parent.mkdir()
    shutil.copy(dataset, copy)
    again, entry2 = release(copy, tmp_path / "out2")
    assert _sha(again) == _sha(archive) and entry2 == entry
    assert not list((tmp_path / "out").glob("*.part"))


def test_card_describes_the_dataset(dataset, tmp_path):
    archive, _ = release(dataset, tmp_path)
    with tarfile.open(archive) as tar:
        card_file = tar.extractfile(f"grasp_bench-tiny-v0.1.0/{CARD_NAME}")
        assert card_file is not None
        card = card_file.read().decode()
    prov = info(dataset)["provenance"]
    assert card.startswith("# grasp_bench-tiny v0.1.0\n")
    for value in (prov["content_hash"], prov["config_hash"], _sha(dataset),
                  "| master seed | 2023 |", "4 clouds of 2 objects", "| bowl | 1 | 1 | 0 |",
                  "| box | 1 | 1 | 0 |",
                  "MIT", "@misc{grasp_bench-tiny-0.1.0,", "@mastersthesis{graspcaps_thesis,",
                  "grasp-bench generate --preset tiny --out-dir DIR",
                  "grasp-bench verify DIR/grasp_bench-tiny-v0.1.0.h5"):
        assert str(value) in card, value
    assert str(dataset.parent) not in card  # nothing of where it was released from


def test_a_config_no_preset_matches_gets_its_recipe_in_the_card(tmp_path):
    path = _dataset(tmp_path / "x.h5", name="lab-set", version="2.1.0")
    with h5py.File(path, "r+") as f:
        cfg = json.loads(f.attrs["config_json"])
        cfg["generate"]["per_class"] = 7
        f.attrs["config_json"] = json.dumps(cfg)
        f.attrs["config_hash"] = config_hash(cfg)
    archive, entry = release(path, tmp_path)
    assert archive.name == "lab-set-v2.1.0.tar.gz"
    with tarfile.open(archive) as tar:
        card_file = tar.extractfile(f"lab-set-v2.1.0/{CARD_NAME}")
        assert card_file is not None
        card = card_file.read().decode()
    assert "No preset shipped" in card and "per_class = 7" in card
    assert "regenerate" not in entry


def test_entry_loads_and_the_archive_downloads_from_127_0_0_1(dataset, tmp_path):
    archive, entry = release(dataset, tmp_path / "host")
    assert entry.startswith("# Registry entry of grasp_bench-tiny-v0.1.0.tar.gz")
    handler = partial(SimpleHTTPRequestHandler, directory=str(tmp_path / "host"))
    handler.log_message = lambda *a: None  # type: ignore[attr-defined]
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02},
                     daemon=True).start()
    try:
        url = f"http://127.0.0.1:{httpd.server_address[1]}/"
        reg_path = tmp_path / "registry.toml"
        reg_path.write_text(entry.replace("mirrors = []", f'mirrors = ["{url}"]'))
        e = load_registry(reg_path).resolve("grasp_bench-tiny")
        (f,) = e.files
        assert (f.name, f.size, f.sha256) == (archive.name, archive.stat().st_size,
                                              _sha(archive))
        assert e.content_hash == info(dataset)["provenance"]["content_hash"]
        assert e.regenerate == "grasp-bench generate --preset tiny --out-dir DIR"
        got = download("grasp_bench-tiny@0.1.0", tmp_path / "data", registry=reg_path)
    finally:
        httpd.shutdown()
        httpd.server_close()
    assert got == tmp_path / "data" / "grasp_bench-tiny-v0.1.0" / "grasp_bench-tiny-v0.1.0.h5"
    assert got.read_bytes() == dataset.read_bytes()
    assert (got.parent / CARD_NAME).is_file()
    result = CliRunner().invoke(main, ["cite", "grasp_bench-tiny", "--registry", str(reg_path)])
    assert result.exit_code == 0 and "@misc{grasp_bench-tiny-0.1.0," in result.stdout


def test_cli_release_prints_the_entry_on_stdout(dataset, tmp_path):
    result = CliRunner().invoke(main, ["release", str(dataset)])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("# Registry entry")
    assert '[datasets."grasp_bench-tiny@0.1.0"]' in result.stdout
    assert result.stderr.strip() == f"wrote {dataset.parent / 'grasp_bench-tiny-v0.1.0.tar.gz'}"


def _error_line(args: list[str]) -> str:
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith("error: ") and len(result.stderr.strip().splitlines()) == 1
    return str(result.stderr)


def test_not_a_dataset_is_refused_in_one_line(tmp_path):
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    assert "not a readable HDF5 file" in _error_line(["release", str(text)])
    assert "no such dataset file" in _error_line(["release", str(tmp_path / "missing.h5")])
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "something-else"
    assert "root attributes missing" in _error_line(["release", str(other)])  # checked first
    assert list(tmp_path.glob("*.tar.gz*")) == []


def test_a_damaged_or_unpublishable_dataset_is_refused(dataset, tmp_path):
    with h5py.File(dataset, "r+") as f:
        f["clouds/scale"][0] = np.float32(2.0)
    with pytest.raises(ChecksumError, match="content hash"):
        release(dataset, tmp_path)
    bad = _dataset(tmp_path / "v.h5", version="v1")
    line = _error_line(["release", str(bad)])
    assert "semantic version" in line
    assert list(tmp_path.glob("*.tar.gz*")) == []


@pytest.mark.parametrize(("name", "version"), [("grasp..tiny", "0.1.0"), ("-tiny", "0.1.0"),
                                               ("tiny@0.1.0", "0.2.0"), ("tiny", "0.1")])
def test_a_name_or_version_the_registry_rejects_is_refused(tmp_path, name, version):
    bad = _dataset(tmp_path / "v.h5", name=name, version=version)
    line = _error_line(["release", str(bad)])
    assert "cannot be published" in line and repr(name) in line
    assert list(tmp_path.glob("*.tar.gz*")) == []


def test_info_of_a_file_already_read_is_info_of_the_file(dataset):
    assert info(dataset, *h5io.read(dataset)) == info(dataset)


def test_unwritable_output_is_one_line(dataset, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(GraspBenchError, match="cannot be written"):
        release(dataset, blocker / "sub")


@pytest.mark.slow
def test_two_generate_runs_give_the_same_archive(catalogue, tmp_path):
    from grasp_bench.data.generate import generate

    tiny = load_generate_config("tiny")
    a, _ = generate(catalogue, tiny, tmp_path / "a")
    b, _ = generate(catalogue, tiny, tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()  # the .h5 files are byte-identical
    assert _sha(release(a, tmp_path / "ra")[0]) == _sha(release(b, tmp_path / "rb")[0])


def test_release_refuses_other_bits_under_a_published_name_and_version(tmp_path):
    """A file named as a registry entry (grasp_bench-novel@1.6.0) whose arrays are not that
    entry's bits is refused in one line, nothing written, as generate says of such a file."""
    src = _dataset(tmp_path / "grasp_bench-novel-v1.6.0.h5", name="grasp_bench-novel",
                   version="1.6.0")
    r = CliRunner().invoke(main, ["release", str(src), "--out-dir", str(tmp_path / "out")])
    assert r.exit_code == 2, r.output
    assert "is not the published grasp_bench-novel@1.6.0" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
