"""``grasp-bench download``: fetch a published dataset version from its mirrors, verify each
file's sha256 before it is used, and extract archives safely.

Each file is fetched with pooch, through :class:`ResumingDownloader`: the bytes go to
``DIR/FILE.part``, which survives an interrupted transfer and is resumed with an HTTP Range
request on the next run (from any mirror: they serve the same bytes). Only a complete file
whose sha256 matches the registry is renamed to ``DIR/FILE``; a mismatch removes it. A file
already in ``DIR`` with the right sha256 is not fetched again.

A transfer that resumed a kept ``.part`` and ends with the wrong sha256 may be the fault
of the kept bytes (stale, from another version, damaged), not of the mirror: the part is
discarded and the file fetched once more from byte 0 on the same mirror before that mirror
is reported.

An archive ``DIR/X.tar.gz`` is extracted into ``DIR/X/`` (when all its members lie in one
top folder, that folder's contents), through a temporary folder renamed when complete; the
last file written into it is ``DIR/X/.grasp_bench-archive.sha256``, the archive's sha256
and each extracted file's. A folder ``DIR/X`` is used as it is only when that marker names
the archive's sha256 and every file is still the one extracted; any other is extracted again
and replaced. An archive with a member that would land outside
the target (absolute, ``..``), a link that points outside it (judged from the top folder
when that folder becomes the target, and resolved again once extracted), or a device or
pipe, is refused with nothing extracted, and removed; an archive that cannot be extracted
for want of space or permission in ``DIR`` is kept, verified, for the next run.
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import os
import posixpath
import shutil
import sys
import tarfile
import tempfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import IO, Any
from urllib.parse import urlparse
from urllib.request import url2pathname

from grasp_bench.errors import ChecksumError, DownloadError
from grasp_bench.logs import get_logger
from grasp_bench.publishing.registry import DatasetEntry, FileEntry, Registry, load_registry

log = get_logger(__name__)

#: Seconds to wait for a connection, and between two reads of a response.
TIMEOUT = (15.0, 60.0)
CHUNK = 1 << 16
ARCHIVE_SUFFIXES = (".tar.gz", ".tgz", ".tar")
#: Written last into an extracted folder: the sha256 of the archive it was extracted from.
MARKER = ".grasp_bench-archive.sha256"


def _show_progress(progress: bool) -> bool:
    return progress and not os.environ.get("GRASP_BENCH_NO_PROGRESS") and sys.stderr.isatty()


class ResumingDownloader:
    """A pooch downloader that keeps the bytes received so far in ``part`` and resumes them
    with an HTTP Range request; it checks size and sha256 before handing the file to pooch.

    Parameters
    ----------
    part : the ``FILE.part`` path kept across runs.
    file : the registry's record of the file (its size and sha256).
    progress : show a tqdm bar on stderr (only on a terminal).
    """

    def __init__(self, part: Path, file: FileEntry, progress: bool = True) -> None:
        self.part = part
        self.file = file
        self.progress = progress
        self.digest = hashlib.sha256()
        #: Bytes in ``part`` now, and when the last call started.
        self.have = 0
        self.start = 0
        #: Whether the last transfer resumed with a Range request.
        self.resumed = False

    @property
    def received(self) -> int:
        """Bytes received by the last call."""
        return self.have - self.start

    def __call__(self, url: str, output_file: str | IO[bytes], pooch: Any) -> None:
        self._open_part()
        self._transfer(url)
        if not self._complete() and self.start:
            # The kept bytes may be the bad ones (stale or damaged): the mirror gets one more
            # try from byte 0 before it is blamed.
            log.info("%s: wrong sha256 after resuming from byte %d; fetching %s from byte 0",
                     self.file.name, self.start, url)
            self._discard()
            self._transfer(url)
        if not self._complete():
            got = self.digest.hexdigest()
            self._discard()
            raise ChecksumError(f"{self.file.name} from {url}: sha256 {got} does not match the "
                                f"registry's {self.file.sha256}; the download was removed")
        if isinstance(output_file, (str, os.PathLike)):
            os.replace(self.part, output_file)
        else:
            with self.part.open("rb") as fh:
                shutil.copyfileobj(fh, output_file)
            self.part.unlink()

    def _transfer(self, url: str) -> None:
        """Append the missing bytes to ``part``."""
        if self.have < self.file.size:
            if urlparse(url).scheme == "file":
                self._copy_local(url)
            else:
                self._fetch_http(url)

    def _complete(self) -> bool:
        return self.have == self.file.size and self.digest.hexdigest() == self.file.sha256

    def _open_part(self) -> None:
        """Hash the bytes already in ``part``; a part longer than the file is discarded."""
        self.digest = hashlib.sha256()
        self.have = self.start = 0
        if not self.part.exists() or self.part.stat().st_size > self.file.size:
            self.part.write_bytes(b"")
            return
        with self.part.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                self.digest.update(chunk)
                self.have += len(chunk)
        self.start = self.have

    def _discard(self) -> None:
        self.part.unlink(missing_ok=True)
        self.digest = hashlib.sha256()
        self.have = self.start = 0

    def _bar(self) -> Any:
        from tqdm import tqdm

        return tqdm(total=self.file.size, initial=self.have, unit="B", unit_scale=True,
                    unit_divisor=1024, desc=self.file.name, leave=False,
                    disable=not _show_progress(self.progress))

    def _fetch_http(self, url: str) -> None:
        import requests

        # identity: Range offsets must count the file's own bytes, not a compressed stream.
        headers = {"Accept-Encoding": "identity"}
        if self.have:
            headers["Range"] = f"bytes={self.have}-"
        with requests.get(url, headers=headers, stream=True, timeout=TIMEOUT) as r:
            r.raise_for_status()
            self.resumed = bool(self.have) and r.status_code == 206
            if self.resumed:
                content_range = r.headers.get("Content-Range", "")
                if not content_range.startswith(f"bytes {self.have}-"):
                    self._discard()
                    raise DownloadError(f"{url}: the server answered the resume request with "
                                          f"Content-Range {content_range!r}; the partial file "
                                          "was removed, run again")
            elif self.have:
                # A server that ignores Range sends the whole file: start again.
                self._discard()
                self.part.write_bytes(b"")
            log.info("%s %s from byte %d", "resuming" if self.resumed else "fetching", url,
                     self.have)
            with self.part.open("ab") as fh, self._bar() as bar:
                for chunk in _chunks(r):
                    self._write(fh, chunk, bar)

    def _copy_local(self, url: str) -> None:
        src = Path(url2pathname(urlparse(url).path))
        with src.open("rb") as fin, self.part.open("ab") as fh, self._bar() as bar:
            fin.seek(self.have)
            for chunk in iter(lambda: fin.read(CHUNK), b""):
                self._write(fh, chunk, bar)

    def _write(self, fh: IO[bytes], chunk: bytes, bar: Any) -> None:
        if self.have + len(chunk) > self.file.size:
            fh.close()
            self._discard()
            raise ChecksumError(f"{self.file.name}: the mirror sends more than the registry's "
                                f"{self.file.size} bytes; the download was removed")
        fh.write(chunk)
        self.digest.update(chunk)
        self.have += len(chunk)
        bar.update(len(chunk))


def _chunks(r: Any) -> Iterator[bytes]:
    """The body of a streamed requests response, as it arrives. ``read1`` hands over every
    byte received before a broken connection (``iter_content`` drops the last partial
    chunk), so that all of them are kept for the resume."""
    import requests
    import urllib3

    read1 = getattr(r.raw, "read1", None)
    if read1 is None:  # pragma: no cover - urllib3 < 2
        yield from r.iter_content(chunk_size=CHUNK)
        return
    try:
        while chunk := read1(CHUNK, decode_content=True):
            yield chunk
    except urllib3.exceptions.ProtocolError as exc:
        raise requests.exceptions.ChunkedEncodingError(exc) from None
    except urllib3.exceptions.HTTPError as exc:  # a read timeout, a TLS error
        raise requests.exceptions.ConnectionError(exc) from None


@contextlib.contextmanager
def _quiet_pooch() -> Iterator[None]:
    """pooch logs every transfer at INFO to its own handler; ours says it once."""
    import pooch

    logger = pooch.get_logger()
    level = logger.level
    logger.setLevel("WARNING")
    try:
        yield
    finally:
        logger.setLevel(level)


def _url(mirror: str, name: str) -> str:
    return mirror.rstrip("/") + "/" + name


def _reason(exc: Exception) -> str:
    """A failed transfer in a few words."""
    import requests

    if isinstance(exc, requests.HTTPError) and exc.response is not None:
        return f"HTTP {exc.response.status_code} {exc.response.reason}".strip()
    if isinstance(exc, requests.ConnectionError) and "refused" in str(exc).lower():
        return "connection refused"
    if isinstance(exc, requests.Timeout):
        return "timed out"
    if isinstance(exc, requests.exceptions.ChunkedEncodingError):
        return "connection broken"
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:160]}"


def fetch_file(entry: DatasetEntry, file: FileEntry, folder: Path, progress: bool = True
               ) -> Path:
    """``folder/file.name``, verified: the file already there if its sha256 matches, else
    fetched from the entry's mirrors in turn (resuming ``file.name.part``)."""
    import pooch
    import requests

    part = folder / f"{file.name}.part"
    failures: list[str] = []
    mismatch = False
    for mirror in entry.mirrors:
        url = _url(mirror, file.name)
        loader = ResumingDownloader(part, file, progress)
        try:
            with _quiet_pooch():
                got = pooch.retrieve(url, known_hash=f"sha256:{file.sha256}", fname=file.name,
                                     path=folder, downloader=loader, progressbar=False)
            return Path(got)
        except ChecksumError:
            mismatch = True
            failures.append(f"{url}: sha256 mismatch")
        except ValueError as exc:
            # pooch hashes the file again after ResumingDownloader's own check, and raises a
            # plain ValueError when they differ (the file changed in between). Any other
            # ValueError is not a mismatch: let it through.
            if "does not match the known hash" not in str(exc):
                raise
            mismatch = True
            failures.append(f"{url}: sha256 mismatch")
        except (requests.RequestException, OSError) as exc:
            note = ""
            if loader.received:
                note = f" after {loader.have} of {file.size} bytes"
            failures.append(f"{url}: {_reason(exc)}{note}")
        log.info("%s", failures[-1])
    kept = part.exists() and part.stat().st_size > 0
    if not kept:
        part.unlink(missing_ok=True)
    hint = (f"; {part.name} is kept: run the same command again to resume" if kept else
            "; check the network or the mirrors, or pass --registry with a reachable one")
    what = f"{entry.spec}: {file.name} could not be fetched ({'; '.join(failures)})"
    if mismatch and not kept:
        raise ChecksumError(what + "; the mirror's copy differs from the registry's sha256, "
                                   "nothing was kept: report the mirror to its host")
    raise DownloadError(what + hint)


def _archive_stem(name: str) -> str | None:
    for suffix in ARCHIVE_SUFFIXES:
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return None


def _escapes(name: str) -> bool:
    """True when a member name is absolute or climbs out with '..'."""
    return (name.startswith(("/", "\\")) or bool(PureWindowsPath(name).drive)
            or ".." in PurePosixPath(name.replace("\\", "/")).parts)


def _inside(path: str, top: str | None) -> bool:
    """True when the relative path ``path`` (normalised) lies in the target folder: in the
    extraction folder, or in ``top`` (the folder itself or below it) when given."""
    if path.startswith("/") or _escapes(path):
        return False
    return top is None or path == top or path.startswith(top + "/")


class _BadArchive(DownloadError):
    """The archive itself cannot be extracted (unreadable, or an unsafe member)."""


def _single_top(members: list[tarfile.TarInfo]) -> str | None:
    """The one top folder all members lie in, whose contents become the target folder; None
    when the members do not share one."""
    tops: set[str] = set()
    for m in members:
        parts = PurePosixPath(m.name).parts
        if not parts:  # "." : the extraction folder itself
            continue
        if len(parts) == 1 and not m.isdir():
            return None
        tops.add(parts[0])
    return tops.pop() if len(tops) == 1 else None


def check_member(member: tarfile.TarInfo, top: str | None = None) -> str | None:
    """Why an archive member is unsafe to extract, or None when it is safe.

    ``top`` is the single top folder that becomes the target folder (:func:`_single_top`),
    when there is one: a link must then stay inside it, not merely inside the archive."""
    if _escapes(member.name):
        return f"member {member.name!r} would be written outside the target folder"
    if member.issym():
        target = posixpath.normpath(posixpath.join(posixpath.dirname(member.name),
                                                   member.linkname))
        if member.linkname.startswith("/") or not _inside(target, top):
            return f"symlink {member.name!r} points outside the target folder " \
                   f"({member.linkname!r})"
    elif member.islnk():
        if not _inside(posixpath.normpath(member.linkname), top):
            return f"hard link {member.name!r} points outside the target folder " \
                   f"({member.linkname!r})"
    elif not (member.isfile() or member.isdir()):
        return f"member {member.name!r} is a device or pipe"
    return None


def _check_members(members: list[tarfile.TarInfo], top: str | None) -> str | None:
    """Why the archive is unsafe to extract, or None: :func:`check_member` on each member;
    no member written through a symlink of the archive (below it, or over it), and no hard
    link to one; no member in the place of :data:`MARKER`."""
    symlinks = {PurePosixPath(m.name).parts for m in members if m.issym()}

    def through_symlink(path: str, itself: bool) -> bool:
        parts = PurePosixPath(path).parts
        return any(parts[:i] in symlinks for i in range(1, len(parts) + (1 if itself else 0)))

    marker = (top, MARKER) if top is not None else (MARKER,)
    for m in members:
        why = check_member(m, top)
        if why is not None:
            return why
        if (through_symlink(m.name, itself=not m.issym())
                or (m.islnk() and through_symlink(m.linkname, itself=True))):
            return f"member {m.name!r} goes through a symlink of the archive, which could " \
                   "take it outside the target folder"
        if PurePosixPath(m.name).parts == marker:
            return f"member {m.name!r} has the name of grasp_bench's extraction marker"
    return None


def _members_within(tar: tarfile.TarFile, archive: Path, limits: ExtractLimits
                    ) -> list[tarfile.TarInfo]:
    """The archive's members, read one header at a time and refused (a DownloadError that
    keeps the verified archive, so that a larger limit can be given) as soon as they pass
    the limits."""
    cap = min(limits.max_bytes,
              max(limits.small, limits.max_expansion * archive.stat().st_size))
    members: list[tarfile.TarInfo] = []
    total = 0
    for m in tar:
        members.append(m)
        total += m.size if m.isfile() else 0
        if len(members) > limits.max_members:
            raise DownloadError(f"{archive}: more than {limits.max_members} members "
                                "(--max-members); nothing was extracted")
        if total > cap:
            raise DownloadError(
                f"{archive}: unpacks to more than {cap / 1e6:.1f} MB ({limits.max_expansion:g} "
                f"times its {archive.stat().st_size / 1e6:.3g} MB, at most "
                f"{limits.max_bytes / 2**30:g} GiB: --max-expansion, --max-extracted-gib); "
                "nothing was extracted, the verified archive is kept")
    return members


def _check_links(root: Path) -> str | None:
    """Why an extracted tree is unsafe (a symlink that resolves outside ``root``), or None.
    Catches what judging each link on its own cannot: a link that climbs through another."""
    real_root = os.path.realpath(root)
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = os.path.join(folder, name)
            if os.path.islink(path):
                real = os.path.realpath(path)
                if real != real_root and not real.startswith(real_root + os.sep):
                    rel = os.path.relpath(path, root)
                    return f"symlink {rel!r} resolves outside the target folder " \
                           f"({os.readlink(path)!r})"
    return None


def _extracted(target: Path, sha256: str) -> bool:
    """True when ``target`` is a folder extracted from the archive with this sha256 and
    every file in it is still the one extracted (the marker lists each one's sha256)."""
    try:
        if not target.is_dir() or target.is_symlink():
            return False
        lines = (target / MARKER).read_text().splitlines()
        return bool(lines) and lines[0] == sha256 and lines[1:] == _listing(target)
    except (OSError, UnicodeDecodeError):
        return False


def _listing(root: Path) -> list[str]:
    """``SHA256 RELATIVE_PATH`` of every file under ``root`` but the marker, sorted."""
    from grasp_bench.files import file_sha256

    rows = []
    for path in sorted(p for p in root.rglob("*") if p.is_file() or p.is_symlink()):
        rel = path.relative_to(root).as_posix()
        if rel in (MARKER, f"{MARKER}.part"):
            continue
        rows.append(f"{file_sha256(path) if path.is_file() else 'link'} {rel}")
    return rows


def _write_marker(root: Path, sha256: str) -> None:
    part = root / f"{MARKER}.part"
    part.write_text("\n".join([sha256, *_listing(root)]) + "\n")
    os.replace(part, root / MARKER)


def _swap_in(new: Path, target: Path) -> None:
    """Rename the folder ``new`` to ``target``, replacing what is there."""
    if not (target.exists() or target.is_symlink()):
        os.replace(new, target)
        return
    # The old one goes into a temporary folder (removed by the next run if this one dies).
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent))
    try:
        os.replace(target, old / "old")
        try:
            os.replace(new, target)
        except OSError:
            with contextlib.suppress(OSError):
                os.replace(old / "old", target)
            raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


@dataclass(frozen=True)
class ExtractLimits:
    """How much an archive may unpack to, checked from its member headers as they are read,
    before anything is written: a registered sha256 proves the archive is the one published,
    not that it is safe to unpack (a 306 KB archive can hold 300 MB of zeros). The defaults
    are far above a dataset archive's (HDF5 of floats compresses 1.1-3 times)."""

    #: At most this many bytes in all ...
    max_bytes: int = 64 * 2**30
    #: ... and at most this many times the archive's own size (or 64 MiB, whichever is more).
    max_expansion: float = 50.0
    max_members: int = 100_000
    small: int = 64 * 2**20


def extract_archive(archive: Path, target: Path, sha256: str,
                    limits: ExtractLimits = ExtractLimits()) -> Path:
    """Extract ``archive`` (tar, tar.gz), whose sha256 is ``sha256``, into the folder
    ``target`` and return it.

    Every member is checked first (:func:`check_member`); one unsafe member refuses the
    whole archive with nothing extracted. Members go to a temporary folder beside
    ``target``; when all lie in one top folder, its contents become ``target``'s. The links
    of the extracted tree are resolved again, the marker file :data:`MARKER` (``sha256``) is
    written last, and the folder is renamed to ``target``. An existing ``target`` whose
    marker holds ``sha256`` is returned as it is; any other ``target`` is replaced.
    Temporary folders of a killed run are removed.

    Raises a DownloadError: a ``_BadArchive`` one when the archive itself is at fault.
    """
    if _extracted(target, sha256):
        return target
    for stale in target.parent.glob(f".{target.name}.*.part"):  # left by a killed run
        shutil.rmtree(stale, ignore_errors=True)
    refused = "the archive was refused and nothing was extracted"
    tmp: Path | None = None
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".part",
                                    dir=target.parent))
        try:
            with tarfile.open(archive, "r:*") as tar:
                members = _members_within(tar, archive, limits)
                top = _single_top(members)
                why = _check_members(members, top)
                if why is not None:
                    raise _BadArchive(f"{archive}: {why}; {refused}")
                if hasattr(tarfile, "data_filter"):
                    tar.extractall(tmp, members=members, filter="data")
                else:  # pragma: no cover - Python < 3.11.4, where check_member is the guard
                    tar.extractall(tmp, members=members)
            root = tmp / top if top is not None else tmp
            if top is not None and [p.name for p in tmp.iterdir()] != [top]:
                raise _BadArchive(f"{archive}: its top folder {top!r} did not extract as one "
                                  f"folder; {refused}")
            why = _check_links(root)
            if why is not None:
                raise _BadArchive(f"{archive}: {why}; {refused}")
        # A truncated or damaged archive fails in tarfile, gzip (BadGzipFile is an OSError)
        # or zlib; a hard link to a member that is not there is a KeyError.
        except (tarfile.TarError, EOFError, zlib.error, gzip.BadGzipFile, KeyError) as exc:
            text = " ".join(str(exc).split())[:200]
            raise _BadArchive(f"{archive}: not a readable tar archive, or an unsafe member "
                              f"({type(exc).__name__}: {text}); nothing was extracted"
                              ) from None
        _write_marker(root, sha256)
        _swap_in(root, target)
    except OSError as exc:  # of the target's file system: full, read-only, no permission
        raise DownloadError(f"{archive}: cannot be extracted into {target} "
                            f"({exc.strerror or exc}); nothing was extracted and the verified "
                            "archive is kept: make room or fix permissions, then run again"
                            ) from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return target


def download(name_or_spec: str, dir: str | Path, registry: str | Path | Registry | None = None,
             progress: bool = True, limits: ExtractLimits = ExtractLimits()) -> Path:
    """Fetch and verify every file of a published dataset version into ``dir``; extract
    archives into ``dir/X/``.

    Parameters
    ----------
    name_or_spec : ``NAME@VERSION``, or ``NAME`` for its newest version.
    dir : the folder for the files (created if missing).
    registry : a registry file or object (default: the one shipped with grasp_bench).
    progress : show progress bars on stderr (only on a terminal).
    limits : how much an archive may unpack to (ExtractLimits).

    Returns
    -------
    The dataset's ``.h5`` file when the version holds exactly one, else the single file or
    extracted folder, else ``dir``.
    """
    reg = registry if isinstance(registry, Registry) else load_registry(registry)
    entry = reg.resolve(name_or_spec)
    if not entry.mirrors:
        how = (f"reproduce it bit for bit instead: {entry.regenerate}" if entry.regenerate
               else "ask its authors for a copy")
        raise DownloadError(f"{entry.spec} is not hosted yet: no mirror is published in "
                              f"{reg.path}; {how}")
    folder = Path(dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DownloadError(f"cannot create {folder}: {exc.strerror or exc}") from None
    results = []
    for file in entry.files:
        path = fetch_file(entry, file, folder, progress)
        stem = _archive_stem(file.name)
        if stem is None:
            results.append(path)
            continue
        try:
            results.append(extract_archive(path, folder / stem, file.sha256, limits))
        except _BadArchive as exc:  # only a bad archive goes; one that did not fit stays
            path.unlink(missing_ok=True)
            raise DownloadError(f"{exc}; {path.name} was removed") from None
    log.info("%s: %d file(s) verified in %s", entry.spec, len(entry.files), folder)
    h5 = [p for r in results for p in ([r] if r.is_file() else sorted(r.glob("*.h5")))
          if p.suffix == ".h5"]
    if len(h5) == 1:
        return h5[0]
    return results[0] if len(results) == 1 else folder
