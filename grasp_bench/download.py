"""``grasp-bench download``: fetch a published dataset version from its mirrors, verify each
file's sha256 before it is used, and extract archives safely.

Each file is fetched with pooch, through :class:`ResumingDownloader`: the bytes go to
``DIR/FILE.part``, which survives an interrupted transfer and is resumed with an HTTP Range
request on the next run (from any mirror: they serve the same bytes). Only a complete file
whose sha256 matches the registry is renamed to ``DIR/FILE``; a mismatch removes it. A file
already in ``DIR`` with the right sha256 is not fetched again.

An archive ``DIR/X.tar.gz`` is extracted into ``DIR/X/`` (when all its members lie in one
top folder, that folder's contents), through a temporary folder renamed when complete. An
archive with a member that would land outside the target (absolute, ``..``), a link that
points outside it, or a device or pipe, is refused before anything is extracted.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import posixpath
import shutil
import sys
import tarfile
import tempfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import IO, Any
from urllib.parse import unquote, urlparse

from .errors import ChecksumError, DownloadError, GraspBenchError
from .logs import get_logger
from .registry import DatasetEntry, FileEntry, Registry, load_registry

log = get_logger(__name__)

#: Seconds to wait for a connection, and between two reads of a response.
TIMEOUT = (15.0, 60.0)
CHUNK = 1 << 16
ARCHIVE_SUFFIXES = (".tar.gz", ".tgz", ".tar")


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

    def __call__(self, url: str, output_file: str | IO[bytes], pooch: Any,
                 check_only: bool = False) -> bool | None:
        if check_only:
            return self._available(url)
        self._open_part()
        if self.have < self.file.size:
            if urlparse(url).scheme == "file":
                self._copy_local(url)
            else:
                self._fetch_http(url)
        got = self.digest.hexdigest()
        if self.have != self.file.size or got != self.file.sha256:
            self._discard()
            raise ChecksumError(f"{self.file.name} from {url}: sha256 {got} does not match the "
                                f"registry's {self.file.sha256}; the download was removed")
        if isinstance(output_file, (str, os.PathLike)):
            os.replace(self.part, output_file)
        else:
            with self.part.open("rb") as fh:
                shutil.copyfileobj(fh, output_file)
            self.part.unlink()
        return None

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

    def _available(self, url: str) -> bool:
        if urlparse(url).scheme == "file":
            return Path(unquote(urlparse(url).path)).is_file()
        import requests

        try:
            r = requests.head(url, timeout=TIMEOUT, allow_redirects=True)
        except requests.RequestException:
            return False
        return bool(r.status_code == 200)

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
        src = Path(unquote(urlparse(url).path))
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
        except ValueError:  # pooch's own hash check (ours runs first; kept as a guard)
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


def check_member(member: tarfile.TarInfo) -> str | None:
    """Why an archive member is unsafe to extract, or None when it is safe."""
    if _escapes(member.name):
        return f"member {member.name!r} would be written outside the target folder"
    if member.issym():
        target = posixpath.normpath(posixpath.join(posixpath.dirname(member.name),
                                                   member.linkname))
        if member.linkname.startswith("/") or _escapes(target):
            return f"symlink {member.name!r} points outside the target folder " \
                   f"({member.linkname!r})"
    elif member.islnk():
        if _escapes(posixpath.normpath(member.linkname)):
            return f"hard link {member.name!r} points outside the target folder " \
                   f"({member.linkname!r})"
    elif not (member.isfile() or member.isdir()):
        return f"member {member.name!r} is a device or pipe"
    return None


def extract_archive(archive: Path, target: Path) -> Path:
    """Extract ``archive`` (tar, tar.gz) into the new folder ``target`` and return it.

    Every member is checked first (:func:`check_member`); one unsafe member refuses the
    whole archive with nothing extracted. Members go to a temporary folder beside
    ``target`` that is renamed when complete. When all members lie in one top folder, its
    contents become ``target``'s. An existing ``target`` is returned as it is; temporary
    folders of a killed run are removed.
    """
    if target.exists():
        return target
    for stale in target.parent.glob(f".{target.name}.*.part"):  # left by a killed run
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent))
    try:
        with tarfile.open(archive, "r:*") as tar:
            members = tar.getmembers()
            for m in members:
                why = check_member(m)
                if why is not None:
                    raise DownloadError(f"{archive}: {why}; the archive was refused and "
                                          "nothing was extracted")
            if hasattr(tarfile, "data_filter"):
                tar.extractall(tmp, members=members, filter="data")
            else:  # pragma: no cover - Python < 3.11.4, where check_member is the guard
                tar.extractall(tmp, members=members)
        top = list(tmp.iterdir())
        single = len(top) == 1 and top[0].is_dir() and not top[0].is_symlink()
        os.replace(top[0] if single else tmp, target)
    except tarfile.TarError as exc:
        raise DownloadError(f"{archive}: not a readable tar archive, or an unsafe member "
                              f"({exc}); nothing was extracted") from None
    except OSError as exc:
        raise DownloadError(f"{archive}: cannot be extracted into {target} "
                              f"({exc.strerror or exc}); nothing was extracted") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def download(name_or_spec: str, dir: str | Path, registry: str | Path | Registry | None = None,
             progress: bool = True) -> Path:
    """Fetch and verify every file of a published dataset version into ``dir``; extract
    archives into ``dir/X/``.

    Parameters
    ----------
    name_or_spec : ``NAME@VERSION``, or ``NAME`` for its newest version.
    dir : the folder for the files (created if missing).
    registry : a registry file or object (default: the one shipped with grasp_bench).
    progress : show progress bars on stderr (only on a terminal).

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
            results.append(extract_archive(path, folder / stem))
        except GraspBenchError:
            path.unlink(missing_ok=True)
            raise
    log.info("%s: %d file(s) verified in %s", entry.spec, len(entry.files), folder)
    h5 = [p for r in results for p in ([r] if r.is_file() else sorted(r.glob("*.h5")))
          if p.suffix == ".h5"]
    if len(h5) == 1:
        return h5[0]
    return results[0] if len(results) == 1 else folder
