"""download and registry: real HTTP on 127.0.0.1 (Range resume, mirrors, corrupt files,
unsafe archives), the shipped registry, cite and CITATION.cff."""

from __future__ import annotations

import hashlib
import io
import re
import socket
import tarfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
import tomli_w
from click.testing import CliRunner

import grasp_bench
from grasp_bench.cli import main
from grasp_bench.errors import ChecksumError, ConfigError, DownloadError, GraspBenchError
from grasp_bench.publishing.download import download
from grasp_bench.publishing.registry import THESIS, load_registry, parse_spec, semver_key

ROOT = Path(__file__).resolve().parents[1]
PAYLOAD = bytes(range(256)) * 800  # 204,800 bytes


@dataclass
class Served:
    """What the test server holds and what it was asked."""

    files: dict[str, bytes] = field(default_factory=dict)
    #: path -> bytes sent before the connection is dropped, on the first request only.
    drop_after: dict[str, int] = field(default_factory=dict)
    ignore_range: bool = False
    requests: list[tuple[str, str | None]] = field(default_factory=list)


class _Handler(BaseHTTPRequestHandler):
    served: Served

    def log_message(self, *args: object) -> None:
        pass

    def do_HEAD(self) -> None:
        self._answer(body=False)

    def do_GET(self) -> None:
        self._answer(body=True)

    def _answer(self, body: bool) -> None:
        s = self.served
        rng = self.headers.get("Range")
        s.requests.append((self.path, rng))
        data = s.files.get(self.path)
        if data is None:
            self.send_error(404)
            return
        start = 0
        m = re.fullmatch(r"bytes=(\d+)-", rng or "")
        if m and not s.ignore_range:
            start = int(m.group(1))
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        self.send_header("Content-Length", str(len(data) - start))
        self.send_header("Accept-Ranges", "bytes")
        self.end_headers()
        if not body:
            return
        cut = s.drop_after.pop(self.path, None)
        if cut is not None:
            self.wfile.write(data[start:start + cut])
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(data[start:])


@pytest.fixture()
def server() -> Iterator[tuple[str, Served]]:
    served = Served()
    handler = type("Handler", (_Handler,), {"served": served})
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02},
                              daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", served
    finally:
        httpd.shutdown()
        httpd.server_close()


def _refused_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}/nothing"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _registry(path: Path, files: dict[str, bytes], mirrors: list[str],
              spec: str = "toy@1.0.0", **extra: object) -> Path:
    table = {
        "description": "a toy", "licence": "MIT", "mirrors": mirrors,
        "files": [{"name": n, "size": len(b), "sha256": _sha(b)} for n, b in files.items()],
        "citation": {"type": "misc", "key": "toy", "title": "Toy"}, **extra,
    }
    path.write_text(tomli_w.dumps({"datasets": {spec: table}}))
    return path


def _one_line_error(result) -> str:
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith("error: ")
    assert len(result.stderr.strip().splitlines()) == 1
    return str(result.stderr)


def _tar_gz(members: list[tuple[tarfile.TarInfo, bytes | None]]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for info, data in members:
            if data is not None:
                info.size = len(data)
            tar.addfile(info, io.BytesIO(data) if data is not None else None)
    return buf.getvalue()


def _member(name: str, kind: bytes = tarfile.REGTYPE, link: str = "") -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type = kind
    info.linkname = link
    return info


# --------------------------------------------------------------------------- transfers


def test_fetch_verifies_and_does_not_fetch_again(server, tmp_path):
    base, served = server
    served.files["/d/toy.h5"] = PAYLOAD
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base + "/d"])
    out = download("toy", tmp_path / "data", registry=reg, progress=False)
    assert out == tmp_path / "data" / "toy.h5" and out.read_bytes() == PAYLOAD
    assert sorted(p.name for p in (tmp_path / "data").iterdir()) == ["toy.h5"]
    n = len(served.requests)
    assert download("toy@1.0.0", tmp_path / "data", registry=reg) == out
    assert len(served.requests) == n  # verified in place, not fetched again


def test_a_corrupt_present_file_is_fetched_again(server, tmp_path):
    base, served = server
    served.files["/toy.h5"] = PAYLOAD
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base])
    (tmp_path / "toy.h5").write_bytes(b"not it")
    assert download("toy", tmp_path, registry=reg).read_bytes() == PAYLOAD


def test_corrupted_download_is_refused_and_removed(server, tmp_path):
    base, served = server
    served.files["/toy.h5"] = PAYLOAD[:-1] + b"\x00"
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base])
    folder = tmp_path / "data"
    with pytest.raises(ChecksumError, match="sha256") as err:
        download("toy", folder, registry=reg)
    assert "\n" not in str(err.value)
    assert list(folder.iterdir()) == []  # no file, no .part, no temporary
    result = CliRunner().invoke(main, ["download", "toy", "--out-dir", str(folder),
                                       "--registry", str(reg)])
    assert "sha256 mismatch" in _one_line_error(result)
    assert list(folder.iterdir()) == []


def test_a_longer_file_is_cut_off_and_refused(server, tmp_path):
    base, served = server
    served.files["/toy.h5"] = PAYLOAD + b"extra"
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base])
    with pytest.raises(ChecksumError):
        download("toy", tmp_path / "d", registry=reg)
    assert list((tmp_path / "d").iterdir()) == []


@pytest.mark.parametrize("first", ["refused", "404"])
def test_mirrors_are_tried_in_turn(server, tmp_path, first):
    base, served = server
    served.files["/second/toy.h5"] = PAYLOAD
    bad = _refused_url() if first == "refused" else base + "/first"
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [bad, base + "/second"])
    assert download("toy", tmp_path / "d", registry=reg).read_bytes() == PAYLOAD
    if first == "404":
        assert [p for p, _ in served.requests] == ["/first/toy.h5", "/second/toy.h5"]


def test_all_mirrors_failing_is_one_line_naming_each(server, tmp_path):
    base, _ = server
    refused = _refused_url()
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [refused, base + "/gone"])
    result = CliRunner().invoke(main, ["download", "toy", "--out-dir", str(tmp_path / "d"),
                                       "--registry", str(reg)])
    line = _one_line_error(result)
    assert "connection refused" in line and "HTTP 404" in line
    assert list((tmp_path / "d").iterdir()) == []


def test_interrupted_transfer_resumes_with_range(server, tmp_path):
    base, served = server
    served.files["/toy.h5"] = PAYLOAD
    served.drop_after["/toy.h5"] = 50_000
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base])
    folder = tmp_path / "d"
    result = CliRunner().invoke(main, ["download", "toy", "--out-dir", str(folder),
                                       "--registry", str(reg)])
    line = _one_line_error(result)
    assert "after 50000 of 204800 bytes" in line and "resume" in line
    part = folder / "toy.h5.part"
    assert part.read_bytes() == PAYLOAD[:50_000]
    assert not (folder / "toy.h5").exists()
    out = download("toy", folder, registry=reg)
    assert out.read_bytes() == PAYLOAD and not part.exists()
    assert served.requests == [("/toy.h5", None), ("/toy.h5", "bytes=50000-")]


def test_an_interrupted_mirror_is_resumed_from_the_next(server, tmp_path):
    base, served = server
    served.files["/a/toy.h5"] = served.files["/b/toy.h5"] = PAYLOAD
    served.drop_after["/a/toy.h5"] = 70_000
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base + "/a", base + "/b"])
    assert download("toy", tmp_path / "d", registry=reg).read_bytes() == PAYLOAD
    assert served.requests == [("/a/toy.h5", None), ("/b/toy.h5", "bytes=70000-")]


def test_a_server_ignoring_range_restarts_from_zero(server, tmp_path):
    base, served = server
    served.files["/toy.h5"] = PAYLOAD
    served.ignore_range = True
    (tmp_path / "toy.h5.part").write_bytes(PAYLOAD[:1000])
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base])
    assert download("toy", tmp_path, registry=reg).read_bytes() == PAYLOAD
    assert served.requests == [("/toy.h5", "bytes=1000-")]


def test_a_stale_full_size_part_is_fetched_again_from_the_same_mirror(server, tmp_path):
    base, served = server
    served.files["/toy.h5"] = PAYLOAD
    (tmp_path / "toy.h5.part").write_bytes(b"\xff" * len(PAYLOAD))  # right size, wrong bytes
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base])
    assert download("toy", tmp_path, registry=reg).read_bytes() == PAYLOAD
    assert served.requests == [("/toy.h5", None)]  # nothing to resume: once, from byte 0
    assert not (tmp_path / "toy.h5.part").exists()


def test_a_resumed_part_with_wrong_bytes_is_fetched_again_from_byte_0(server, tmp_path):
    base, served = server
    served.files["/a/toy.h5"] = served.files["/b/toy.h5"] = PAYLOAD
    (tmp_path / "toy.h5.part").write_bytes(b"\xff" * 1000)
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [base + "/a", base + "/b"])
    assert download("toy", tmp_path, registry=reg).read_bytes() == PAYLOAD
    assert served.requests == [("/a/toy.h5", "bytes=1000-"), ("/a/toy.h5", None)]


def test_file_url_mirror(tmp_path):
    src = tmp_path / "a mirror"  # quoted as %20 in its file:// URL
    src.mkdir()
    (src / "toy.h5").write_bytes(PAYLOAD)
    reg = _registry(tmp_path / "r.toml", {"toy.h5": PAYLOAD}, [src.as_uri()])
    assert download("toy", tmp_path / "d", registry=reg).read_bytes() == PAYLOAD


# --------------------------------------------------------------------------- archives


def test_archive_is_extracted_once_into_its_folder(server, tmp_path):
    base, served = server
    archive = _tar_gz([(_member("toy-v1.0.0", tarfile.DIRTYPE), None),
                       (_member("toy-v1.0.0/toy-v1.0.0.h5"), PAYLOAD),
                       (_member("toy-v1.0.0/CARD.md"), b"# toy\n"),
                       (_member("toy-v1.0.0/card-link", tarfile.SYMTYPE, "CARD.md"), None)])
    served.files["/toy-v1.0.0.tar.gz"] = archive
    reg = _registry(tmp_path / "r.toml", {"toy-v1.0.0.tar.gz": archive}, [base])
    folder = tmp_path / "d"
    (folder / ".toy-v1.0.0.killed.part" / "half").mkdir(parents=True)  # a killed extraction
    out = download("toy", folder, registry=reg)
    assert out == folder / "toy-v1.0.0" / "toy-v1.0.0.h5" and out.read_bytes() == PAYLOAD
    assert (folder / "toy-v1.0.0" / "card-link").read_bytes() == b"# toy\n"
    assert sorted(p.name for p in folder.iterdir()) == ["toy-v1.0.0", "toy-v1.0.0.tar.gz"]
    n = len(served.requests)
    assert download("toy", folder, registry=reg) == out and len(served.requests) == n


UNSAFE = {
    "dot-dot": [(_member("../evil.txt"), b"x")],
    "dot-dot-inside": [(_member("toy/../../evil.txt"), b"x")],
    "absolute": [(_member("/tmp/evil.txt"), b"x")],
    "symlink-out": [(_member("toy/link", tarfile.SYMTYPE, "../../outside"), None)],
    "symlink-absolute": [(_member("toy/link", tarfile.SYMTYPE, "/etc/passwd"), None)],
    "hardlink-out": [(_member("toy/hard", tarfile.LNKTYPE, "../outside.txt"), None)],
    "device": [(_member("toy/dev", tarfile.CHRTYPE), None)],
    # The top folder "toy" becomes the target: links are judged from inside it.
    "symlink-up-from-top": [(_member("toy/up", tarfile.SYMTYPE, ".."), None)],
    "symlink-beside-top": [(_member("toy/s", tarfile.SYMTYPE, "../secret.txt"), None)],
    "hardlink-beside-top": [(_member("toy/h", tarfile.LNKTYPE, "secret.txt"), None)],
    # Two top entries (nothing stripped): x looks inside on its own, but climbs through d.
    "symlink-through-symlink": [(_member("other.txt"), b"x"),
                                (_member("toy/x", tarfile.SYMTYPE, "d/../.."), None),
                                (_member("toy/d", tarfile.SYMTYPE, "."), None)],
    "file-below-symlink": [(_member("other.txt"), b"x"),
                           (_member("toy/x", tarfile.SYMTYPE, "d/../.."), None),
                           (_member("toy/d", tarfile.SYMTYPE, "."), None),
                           (_member("toy/x/evil.txt"), b"x")],
}


@pytest.mark.parametrize("kind", sorted(UNSAFE))
def test_unsafe_archive_is_refused_and_nothing_extracted(server, tmp_path, kind):
    base, served = server
    good = [(_member("toy/ok.txt"), b"fine")]
    archive = _tar_gz(good + UNSAFE[kind] + [(_member("toy/after.txt"), b"late")])
    served.files["/toy.tar.gz"] = archive
    reg = _registry(tmp_path / "r.toml", {"toy.tar.gz": archive}, [base])
    folder = tmp_path / "a" / "b"
    result = CliRunner().invoke(main, ["download", "toy", "--out-dir", str(folder),
                                       "--registry", str(reg)])
    line = _one_line_error(result)
    assert "outside the target folder" in line or "device or pipe" in line
    assert "nothing was extracted" in line
    assert list(folder.iterdir()) == []  # no folder, no temporary, the archive removed
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["b"]


def _big_archive() -> bytes:
    """A tar.gz that does not compress to nothing (so that half of it is a truncated one)."""
    data = b"".join(hashlib.sha256(i.to_bytes(4, "big")).digest() for i in range(4000))
    return _tar_gz([(_member("toy/a.bin"), data), (_member("toy/b.bin"), data[::-1])])


def test_a_truncated_archive_is_one_line_and_removed(server, tmp_path):
    base, served = server
    archive = _big_archive()
    cut = archive[: len(archive) // 2]  # and the registry's sha256 is that of the cut bytes
    served.files["/toy.tar.gz"] = cut
    reg = _registry(tmp_path / "r.toml", {"toy.tar.gz": cut}, [base])
    folder = tmp_path / "d"
    result = CliRunner().invoke(main, ["download", "toy", "--out-dir", str(folder),
                                       "--registry", str(reg)])
    line = _one_line_error(result)
    assert "not a readable tar archive" in line and "EOFError" in line
    assert "toy.tar.gz was removed" in line
    assert list(folder.iterdir()) == []  # nothing extracted, no temporary, no archive


def test_unreadable_archive_is_one_line(server, tmp_path):
    base, served = server
    served.files["/toy.tar.gz"] = b"this is not gzip"
    reg = _registry(tmp_path / "r.toml", {"toy.tar.gz": b"this is not gzip"}, [base])
    with pytest.raises(GraspBenchError, match="not a readable tar archive"):
        download("toy", tmp_path / "d", registry=reg)
    assert list((tmp_path / "d").iterdir()) == []


def _marker(folder: Path) -> Path:
    return folder / ".grasp_bench-archive.sha256"


def test_an_extracted_folder_is_trusted_only_with_the_archives_marker_and_its_files(server,
                                                                                    tmp_path):
    base, served = server
    archive = _tar_gz([(_member("toy/toy.h5"), PAYLOAD), (_member("toy/CARD.md"), b"# toy\n")])
    served.files["/toy.tar.gz"] = archive
    reg = _registry(tmp_path / "r.toml", {"toy.tar.gz": archive}, [base])
    folder = tmp_path / "d"
    (folder / "toy").mkdir(parents=True)
    (folder / "toy" / "toy.h5").write_bytes(b"an older or half-written folder")
    out = download("toy", folder, registry=reg)  # no marker: extracted again, replaced
    assert out == folder / "toy" / "toy.h5" and out.read_bytes() == PAYLOAD
    assert _marker(folder / "toy").read_text().splitlines() == [
        _sha(archive), f"{_sha(b'# toy' + bytes([10]))} CARD.md", f"{_sha(PAYLOAD)} toy.h5"]
    assert sorted(p.name for p in (folder / "toy").iterdir()) == [
        ".grasp_bench-archive.sha256", "CARD.md", "toy.h5"]
    n = len(served.requests)
    stamp = out.stat().st_mtime_ns
    assert download("toy", folder, registry=reg) == out  # all as extracted: used as it is
    assert out.stat().st_mtime_ns == stamp
    (folder / "toy" / "toy.h5").write_bytes(PAYLOAD[:-1] + b"!")  # an extracted file edited
    assert download("toy", folder, registry=reg).read_bytes() == PAYLOAD  # extracted again
    (folder / "toy" / "CARD.md").write_text("edited")
    assert download("toy", folder, registry=reg) == out
    assert (folder / "toy" / "CARD.md").read_bytes() == b"# toy\n"
    _marker(folder / "toy").write_text("0" * 64 + "\n")  # another archive's folder
    (folder / "toy" / "junk").write_text("x")
    assert download("toy", folder, registry=reg) == out
    assert (folder / "toy" / "CARD.md").read_bytes() == b"# toy\n"
    assert not (folder / "toy" / "junk").exists()
    _marker(folder / "toy").unlink()
    assert download("toy", folder, registry=reg).read_bytes() == PAYLOAD
    assert _marker(folder / "toy").is_file()
    assert len(served.requests) == n  # the archive was verified in place each time
    assert sorted(p.name for p in folder.iterdir()) == ["toy", "toy.tar.gz"]


def test_an_archive_that_does_not_fit_is_kept_for_the_next_run(server, tmp_path):
    import resource
    import signal

    base, served = server
    archive = _tar_gz([(_member("toy/toy.h5"), PAYLOAD)])  # a few KiB, 200 KiB extracted
    assert len(archive) < 32_768
    served.files["/toy.tar.gz"] = archive
    reg = _registry(tmp_path / "r.toml", {"toy.tar.gz": archive}, [base])
    folder = tmp_path / "d"
    # A real write failure on the target's file system: files past 64 KiB fail with EFBIG,
    # as they would on a full disk with ENOSPC.
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (65_536, limit[1]))
    try:
        with pytest.raises(DownloadError) as err:
            download("toy", folder, registry=reg)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, limit)
        signal.signal(signal.SIGXFSZ, handler)
    assert "File too large" in str(err.value) and "archive is kept" in str(err.value)
    assert "\n" not in str(err.value)
    assert sorted(p.name for p in folder.iterdir()) == ["toy.tar.gz"]  # no folder, no temp
    n = len(served.requests)
    assert download("toy", folder, registry=reg).read_bytes() == PAYLOAD
    assert len(served.requests) == n  # the kept archive was used, not fetched again


@pytest.mark.parametrize("kind", ["expansion", "total", "members"])
def test_an_archive_past_the_extraction_limits_is_refused_and_kept(server, tmp_path, kind):
    """A correctly registered archive that would unpack to too much (a 300 KB archive of 300
    MB of zeros, scaled down here by the limits) is refused from its headers, nothing
    extracted, and kept so that a larger limit can be given."""
    base, served = server
    zeros = bytes(3_000_000)
    members = [(_member("toy/zeros.bin"), zeros)] if kind != "members" else [
        (_member(f"toy/f{i}.txt"), b"x") for i in range(30)]
    archive = _tar_gz(members)
    served.files["/toy.tar.gz"] = archive
    reg = _registry(tmp_path / "r.toml", {"toy.tar.gz": archive}, [base])
    folder = tmp_path / "d"
    limit = {"expansion": ["--max-expansion", "100"],
             "total": ["--max-extracted-gib", str(1_000_000 / 2**30)],
             "members": ["--max-members", "10"]}[kind]
    args = ["download", "toy", "--out-dir", str(folder), "--registry", str(reg)]
    if kind == "expansion":  # below the 64 MiB that any archive may unpack to, set lower here
        from grasp_bench.publishing.download import ExtractLimits

        with pytest.raises(DownloadError, match="unpacks to more than") as err:
            download("toy", folder, registry=reg,
                     limits=ExtractLimits(max_expansion=100, small=0))
        assert "\n" not in str(err.value) and len(zeros) > 100 * len(archive)
    else:
        line = _one_line_error(CliRunner().invoke(main, args + limit))
        assert ("unpacks to more than" in line or "members" in line) and "nothing was" in line
    assert sorted(p.name for p in folder.iterdir()) == ["toy.tar.gz"]
    assert download("toy", folder, registry=reg).is_dir()  # the default limits let it through


# --------------------------------------------------------------------------- registry


def test_shipped_registry_is_valid_and_not_hosted():
    reg = load_registry()
    assert reg.names() == ["grasp_bench-clutter", "grasp_bench-kinect", "grasp_bench-novel",
                           "grasp_bench-scans",
                           "grasp_bench-small", "grasp_bench-thesis"]
    small = reg.resolve("grasp_bench-small")
    assert small.spec == "grasp_bench-small@0.6.0" and small.mirrors == ()
    assert small.regenerate == "grasp-bench generate --preset small --out-dir DIR"
    for e in reg.entries:
        short = e.name.split("-", 1)[1]
        presets = ROOT / "grasp_bench" / "presets"
        preset = presets / (f"{short}.toml" if short.startswith("clutter")
                            else f"generate-{short}.toml")
        assert f'version = "{e.version}"' in preset.read_text()  # the version it writes
        assert e.note and e.licence == "MIT" and e.citation.key


def test_download_of_an_unhosted_version_says_how_to_regenerate(tmp_path):
    result = CliRunner().invoke(main, ["download", "grasp_bench-small", "--out-dir", str(tmp_path)])
    line = _one_line_error(result)
    assert "not hosted yet" in line
    assert line.rstrip().endswith("grasp-bench generate --preset small --out-dir DIR")
    assert list(tmp_path.iterdir()) == []


def test_unknown_name_and_version_list_the_valid_ones(tmp_path):
    result = CliRunner().invoke(main, ["download", "grasp_bench-huge"])
    assert ("valid names are: grasp_bench-clutter, grasp_bench-kinect, grasp_bench-novel, "
            "grasp_bench-scans, "
            "grasp_bench-small, grasp_bench-thesis" in _one_line_error(result))
    result = CliRunner().invoke(main, ["cite", "grasp_bench-small@9.9.9"])
    assert "valid versions are: 0.6.0" in _one_line_error(result)
    result = CliRunner().invoke(main, ["cite", "small@latest"])
    assert "NAME@VERSION" in _one_line_error(result)


def test_name_alone_picks_the_newest_semantic_version(tmp_path):
    path = tmp_path / "r.toml"
    cit = {"type": "misc", "key": "k", "title": "T"}
    path.write_text(tomli_w.dumps({"datasets": {
        f"toy@{v}": {"citation": cit} for v in ("0.2.0", "0.10.0", "0.9.1", "1.0.0-rc.1")}}))
    reg = load_registry(path)
    assert reg.resolve("toy").version == "0.10.0"  # numeric, and releases before pre-releases
    assert reg.versions("toy") == ["0.2.0", "0.9.1", "0.10.0", "1.0.0-rc.1"]
    assert semver_key("1.0.0-rc.1") < semver_key("1.0.0") < semver_key("1.0.1")
    assert semver_key("1.0.0-alpha.2") < semver_key("1.0.0-alpha.10") < semver_key("1.0.0-beta")
    assert parse_spec("toy@0.1.0") == ("toy", "0.1.0") and parse_spec("toy") == ("toy", None)


@pytest.mark.parametrize(("table", "message"), [
    ({"mirrors": ["http://x"], "citation": {"type": "misc", "key": "k", "title": "T"}},
     "mirrors are listed but no files"),
    ({"files": [{"name": "../x.h5", "size": 1, "sha256": "0" * 64}],
      "citation": {"type": "misc", "key": "k", "title": "T"}}, "plain file name"),
    ({"files": [{"name": "x.h5", "size": 1, "sha256": "abc"}],
      "citation": {"type": "misc", "key": "k", "title": "T"}}, "64 lower-case hex"),
    ({"mirrors": ["ftp://x"], "files": [{"name": "x.h5", "size": 1, "sha256": "0" * 64}],
      "citation": {"type": "misc", "key": "k", "title": "T"}}, "not an http"),
    ({"citation": {"type": "misc", "title": "T"}}, "missing key"),
    ({"citation": {"type": "misc", "key": "k", "title": "{T"}}, "unbalanced braces"),
    ({"licence": "MIT", "colour": "red", "citation": {"type": "misc", "key": "k"}},
     "unknown key(s) colour; valid keys are: description, licence"),
])
def test_malformed_registry_entries_are_one_line(tmp_path, table, message):
    path = tmp_path / "r.toml"
    path.write_text(tomli_w.dumps({"datasets": {"toy@1.0.0": table}}))
    with pytest.raises(ConfigError) as err:
        load_registry(path)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(path) in str(err.value)


def test_malformed_registry_files_are_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[datasets\n")
    result = CliRunner().invoke(main, ["cite", "x", "--registry", str(bad)])
    assert "not valid TOML" in _one_line_error(result)
    result = CliRunner().invoke(main, ["cite", "x", "--registry", str(tmp_path / "none.toml")])
    assert "no such file" in _one_line_error(result)
    bad.write_text(tomli_w.dumps({"datasets": {"toy": {}}}))
    with pytest.raises(ConfigError, match="must name a version"):
        load_registry(bad)


# --------------------------------------------------------------------------- citation


def test_cite_prints_the_dataset_and_the_thesis():
    result = CliRunner().invoke(main, ["cite", "grasp_bench-small"])
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert text.startswith("@misc{grasp_bench-small-0.6.0,")
    assert "{{grasp\\_bench developers}}" in text  # a corporate author, LaTeX-safe
    assert "@mastersthesis{graspcaps_thesis," in text
    assert "Are capsule networks sufficient for grasping familiar objects?" in text
    assert "school = {University of Groningen}" in text
    assert "author" not in text.split("@mastersthesis")[1].split("}\n")[0].split("%")[0]
    assert text.count("{") == text.count("}")


def _cff_top_level(text: str) -> dict[str, str]:
    """The top-level scalar keys of a CFF file (enough YAML for this test)."""
    out = {}
    for line in text.splitlines():
        m = re.match(r"([A-Za-z-]+):\s*(.*)$", line)
        if m and m.group(2):
            out[m.group(1)] = m.group(2).strip().strip('"')
    return out


def test_citation_cff_parses_and_matches_the_package():
    text = (ROOT / "CITATION.cff").read_text()
    top = _cff_top_level(text)
    assert top["cff-version"] == "1.2.0"
    assert top["version"] == grasp_bench.__version__
    assert top["title"] == "grasp_bench" and top["license"] == "MIT"
    assert 'license = { text = "MIT" }' in (ROOT / "pyproject.toml").read_text()
    assert "  - name: \"grasp_bench developers\"" in text
    try:
        import yaml
    except ImportError:  # pragma: no cover - PyYAML is optional
        return
    data = yaml.safe_load(text)
    assert data["version"] == grasp_bench.__version__ and data["message"]
    (thesis,) = data["references"]
    assert thesis["type"] == "thesis" and thesis["title"] == dict(THESIS.fields)["title"]
    assert thesis["institution"]["name"] == "University of Groningen" and thesis["authors"]
