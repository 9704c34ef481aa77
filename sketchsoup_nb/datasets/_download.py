"""Downloading the public datasets: resumable, checksummed, safely unpacked.

The package ships no third-party images. The scripts in ``datasets_scripts/``
fetch the public originals (MPEG-7 CE-Shape-1, Quick, Draw!, the UCI leaves,
the Weizmann horses) for users who are online, with the machinery here:

- :func:`download` fetches one URL with the standard library only, into
  ``dest + ".part"``, resumes an interrupted transfer with an HTTP ``Range``
  request, verifies the checksum by streaming the file, and only then renames
  it to ``dest``, so a file at ``dest`` is always complete.
- :func:`extract` unpacks zip and tar archives and refuses members that would
  land outside the destination folder.
- :class:`DatasetSpec` describes a dataset: where its files are, their
  published checksums, how to convert them to a folder of PNGs, and the
  licence and citation to keep beside the images.
- :func:`fetch_dataset` runs the three steps and writes ``SOURCE.txt``.

Where a publisher gives no checksum, :func:`fetch_dataset` trusts the first
download and records its SHA-256 in ``<cache>/checksums.json``; every later
download of that URL must match it.

Silhouettes (MPEG-7 shapes, leaves, horse masks) are written white on black
(foreground 255, background 0), like ``../shared/data``; doodles are black
strokes on white paper, like every sketch in the package.
"""

import argparse
import contextlib
import datetime
import hashlib
import http.client
import json
import lzma
import os
import re
import shutil
import sys
import tarfile
import tempfile
import textwrap
import urllib.error
import urllib.parse
import urllib.request
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath

import cv2
import numpy as np

from .._images import to_uint8
from .._validate import check_int, check_number
from ..errors import FormatError, InputError, SketchSoupError
from ..io import read_image

__all__ = [
    "DatasetSpec",
    "RemoteFile",
    "default_cache",
    "download",
    "extract",
    "fetch_dataset",
    "file_digest",
    "fit_longest_side",
    "read_gray",
    "read_color",
    "run_script",
    "script_parser",
    "white_on_black",
    "write_png",
]

#: Sent with every request: some servers refuse urllib's default agent.
USER_AGENT = "sketchsoup_nb-datasets/1 (Python urllib)"

#: Name of the trust-on-first-use record inside the cache folder.
CHECKSUMS_FILE = "checksums.json"

_HEX = re.compile(r"^[0-9a-f]+$")
_DIGEST_LENGTHS = {"sha256": 64, "md5": 32}
_DIGEST_NAMES = {"sha256": "SHA-256", "md5": "MD5"}


def _note(message):
    # Notes go to stderr so that a script's stdout stays clean for its result.
    print(f"note: {message}", file=sys.stderr)


# ---------------------------------------------------------------------------
# checksums


def _check_digest(value, algorithm):
    if value is None:
        return None
    if not isinstance(value, str):
        raise InputError(f"{algorithm} must be a hexadecimal string, got {type(value).__name__}")
    digest = value.strip().lower()
    length = _DIGEST_LENGTHS[algorithm]
    if len(digest) != length or not _HEX.match(digest):
        raise InputError(
            f"{algorithm}={value!r} is not a {_DIGEST_NAMES[algorithm]} digest: "
            f"expected {length} hexadecimal characters"
        )
    return digest


def file_digest(path, algorithms=("sha256",), *, chunk_size=1 << 20):
    """Hash a file by streaming it, never holding it whole in memory.

    Parameters
    ----------
    path : str or os.PathLike
        The file to hash.
    algorithms : sequence of {"sha256", "md5"}
        The digests to compute, all in one pass over the file.
    chunk_size : int
        Bytes read at a time.

    Returns
    -------
    dict
        Lower-case hexadecimal digest for each algorithm.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> _ = p.write_bytes(b"abc")
    >>> file_digest(p)["sha256"][:16]
    'ba7816bf8f01cfea'
    """
    # Integrity checks, not security: MD5 must work on FIPS builds too.
    hashes = {name: hashlib.new(name, usedforsecurity=False) for name in algorithms}
    with open(path, "rb") as f:
        while chunk := f.read(chunk_size):
            for h in hashes.values():
                h.update(chunk)
    return {name: h.hexdigest() for name, h in hashes.items()}


def _mismatches(actual, expected):
    return [(algo, want, actual[algo]) for algo, want in expected.items() if actual[algo] != want]


# ---------------------------------------------------------------------------
# progress


class _Progress:
    """One interface over the three kinds of ``progress=`` the package accepts."""

    def __init__(self, progress, desc):
        self._bar = None
        self._fn = None
        self._owned = False
        self._total = None
        if progress is None or progress is False:
            return
        if progress is True:
            self._owned = True
            self._desc = desc
        elif hasattr(progress, "update"):
            self._bar = progress
        elif callable(progress):
            self._fn = progress
        else:
            raise InputError(
                "progress must be None, True (a tqdm bar), a callable(n_bytes_done, n_total) "
                f"or an object with update(n), got {type(progress).__name__}"
            )

    def start(self, done, total):
        self._total = total
        if self._owned and self._bar is None:
            # Made here, once the size is known, so the bar does not first show "?".
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=total,
                initial=done,
                unit="B",
                unit_scale=True,
                unit_divisor=1024,
                desc=self._desc,
            )
        elif self._bar is not None:
            # A restart from zero must rewind the bar, not keep counting.
            if hasattr(self._bar, "reset"):
                self._bar.reset(total=total)
            else:
                self._bar.total = total
            if done:
                self._bar.update(done)
        elif self._fn is not None:
            self._fn(done, total)

    def advance(self, n, done):
        if self._bar is not None:
            self._bar.update(n)
        elif self._fn is not None:
            self._fn(done, self._total)

    def close(self):
        if self._owned and self._bar is not None:
            self._bar.close()


# ---------------------------------------------------------------------------
# download


def _check_url(url, name="url"):
    if not isinstance(url, str) or not url:
        raise InputError(f"{name} must be a non-empty http(s) URL string, got {url!r}")
    parsed = urllib.parse.urlsplit(url)
    if parsed.scheme not in ("http", "https") or not parsed.netloc:
        raise InputError(
            f"{name} {url!r} is not an http:// or https:// URL; "
            "for a file you already have, copy it into the cache folder instead"
        )
    return url


def _filename_from_url(url):
    name = PurePosixPath(urllib.parse.unquote(urllib.parse.urlsplit(url).path)).name
    if not name or name in (".", ".."):
        raise InputError(
            f"cannot tell a file name from the URL {url!r}: give RemoteFile(filename=)"
        )
    return name


def _content_range(value):
    """Parse ``bytes START-END/TOTAL`` or ``bytes */TOTAL``; None where absent."""
    match = re.match(r"^\s*bytes\s+(?:(\d+)-(\d+)|\*)/(\d+|\*)\s*$", value or "")
    if not match:
        return None, None
    start = int(match.group(1)) if match.group(1) is not None else None
    total = int(match.group(3)) if match.group(3) != "*" else None
    return start, total


def _interrupted(url, part, done, total, reason):
    of_total = f" of {total}" if total is not None else ""
    return SketchSoupError(
        f"the download of {url} was interrupted after {done}{of_total} bytes ({reason}). "
        f"The partial file '{part}' was kept: run the same command again to resume it."
    )


def _http_error(url, dest, err):
    what = {
        404: "the file is not there (it may have moved)",
        403: "the server refused access",
        410: "the file was removed",
    }.get(err.code, "the server answered with an error")
    return SketchSoupError(
        f"could not download {url} to '{dest}': HTTP {err.code} {err.reason}: {what}. "
        "Check the URL against the dataset's home page (datasets_scripts/README.md lists them) "
        "and pass the new location with --url (url= in Python)."
    )


def _fetch_to_part(url, part, dest, report, chunk_size, timeout):
    """Write the bytes at ``url`` into ``part``, resuming what is already there."""
    # At most two rounds: the second one, from zero, only after a server
    # answered a resume request in a way that cannot be appended to.
    for _round in range(2):
        offset = part.stat().st_size if part.exists() else 0
        headers = {"User-Agent": USER_AGENT}
        if offset:
            headers["Range"] = f"bytes={offset}-"
        request = urllib.request.Request(url, headers=headers)
        try:
            response = urllib.request.urlopen(request, timeout=timeout)
        except urllib.error.HTTPError as err:
            try:
                if err.code == 416 and offset:
                    _, total = _content_range(err.headers.get("Content-Range"))
                    if total == offset:
                        # Nothing past what we have: the .part is the whole file.
                        report.start(offset, total)
                        return
                    part.unlink()
                    continue
                raise _http_error(url, dest, err) from None
            finally:
                err.close()
        except (urllib.error.URLError, OSError, http.client.HTTPException) as err:
            reason = getattr(err, "reason", err)
            raise SketchSoupError(
                f"could not download {url} to '{dest}': {reason}. Check that this machine "
                "is online and can reach that host (proxy settings come from the "
                "http_proxy/https_proxy environment variables), then run again"
                + (f"; the partial file '{part}' is kept and will be resumed" if offset else "")
                + "."
            ) from err
        with response:
            if response.status == 206:
                start, total = _content_range(response.headers.get("Content-Range"))
                if start != offset:
                    part.unlink()
                    continue
                mode = "ab"
            else:
                if offset:
                    _note(f"{url} does not support resuming: downloading it again from the start")
                offset = 0
                mode = "wb"
                length = response.headers.get("Content-Length", "")
                total = int(length) if length.strip().isdigit() else None
            report.start(offset, total)
            done = offset
            with open(part, mode) as f:
                while True:
                    try:
                        chunk = response.read(chunk_size)
                    except (OSError, http.client.HTTPException) as err:
                        raise _interrupted(url, part, done, total, err) from err
                    if not chunk:
                        break
                    f.write(chunk)
                    done += len(chunk)
                    report.advance(len(chunk), done)
            if total is not None and done < total:
                raise _interrupted(url, part, done, total, "the connection closed early")
            return
    raise SketchSoupError(
        f"{url} answered two resume requests with byte ranges that do not fit the partial "
        f"file '{part}'; delete it and run again, or try another mirror with --url."
    )


def _download(url, dest, *, sha256=None, md5=None, progress=None, chunk_size=1 << 20, timeout=60):
    """:func:`download`, also returning the digests it computed (always SHA-256)."""
    url = _check_url(url)
    expected = {
        algo: digest
        for algo, digest in (
            ("sha256", _check_digest(sha256, "sha256")),
            ("md5", _check_digest(md5, "md5")),
        )
        if digest is not None
    }
    chunk_size = check_int(chunk_size, "chunk_size", low=1)
    timeout = check_number(timeout, "timeout", low=0)
    if timeout == 0:
        raise InputError("timeout must be a positive number of seconds, got 0")
    if not isinstance(dest, str | os.PathLike):
        raise InputError(f"dest must be a file path, got {type(dest).__name__}")
    dest = Path(dest)
    algorithms = ("sha256", *(a for a in expected if a != "sha256"))

    if dest.exists():
        if not dest.is_file():
            raise InputError(f"dest '{dest}' exists and is not a file: choose another path")
        actual = file_digest(dest, algorithms)
        if not _mismatches(actual, expected):
            return dest, actual
        algo, want, got = _mismatches(actual, expected)[0]
        _note(
            f"'{dest}' is already there but its {_DIGEST_NAMES[algo]} is {got}, not {want}: "
            "downloading it again"
        )
        dest.unlink()

    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    report = _Progress(progress, dest.name)
    try:
        _fetch_to_part(url, part, dest, report, chunk_size, timeout)
    finally:
        report.close()

    actual = file_digest(part, algorithms)
    bad = _mismatches(actual, expected)
    if bad:
        part.unlink()
        algo, want, got = bad[0]
        raise FormatError(
            f"the file downloaded from {url} does not match its checksum: expected "
            f"{_DIGEST_NAMES[algo]} {want}, got {got}. It was deleted, and '{dest}' was not "
            "written. Run again in case it was damaged on the way; if it fails again the "
            "publisher may have changed the file: check the dataset's home page and pass the "
            "new checksum with --sha256 (sha256= in Python)."
        )
    os.replace(part, dest)
    return dest, actual


def download(url, dest, *, sha256=None, md5=None, progress=None, chunk_size=1 << 20, timeout=60):
    """Download ``url`` to ``dest``, resuming an earlier attempt, and verify it.

    The bytes go to ``dest + ".part"``. When that file exists (an earlier
    attempt was interrupted) the request asks for the rest with an HTTP
    ``Range: bytes=N-`` header; a server that ignores it and sends the whole
    file again (status 200) is handled by starting over, and one that answers
    416 with the size of the partial file means it was already complete. The
    finished file is hashed by streaming it; only when every given checksum
    matches is it renamed, atomically, to ``dest``.

    Parameters
    ----------
    url : str
        An ``http://`` or ``https://`` URL. Redirects are followed.
    dest : str or os.PathLike
        Where the file goes. Its folder is created. When it already exists
        and matches the checksums, nothing is downloaded; when it exists and
        no checksum is given, it is trusted as it is.
    sha256, md5 : str, optional
        Expected hexadecimal digests. MD5 is accepted because some publishers
        give nothing else; prefer SHA-256.
    progress : None, True, callable or tqdm-like, optional
        ``True`` shows a ``tqdm.auto`` bar; a callable is called as
        ``progress(n_bytes_done, n_total)`` (``n_total`` is None when the server
        does not say); an object with ``update(n)`` (a ``tqdm``) is advanced by
        the bytes received.
    chunk_size : int
        Bytes read from the network and hashed at a time.
    timeout : float
        Seconds to wait for the server before giving up on a read.

    Returns
    -------
    pathlib.Path
        ``dest``.

    Raises
    ------
    InputError
        A malformed URL, checksum or argument.
    FormatError
        The downloaded file does not match a checksum. The ``.part`` file is
        deleted and ``dest`` is not written.
    SketchSoupError
        The network failed (the message names the URL and the file). An
        interrupted transfer keeps its ``.part`` file so the next call resumes.

    Examples
    --------
    >>> download("https://example.org/data.zip", "cache/data.zip",
    ...          sha256="0" * 64)  # doctest: +SKIP
    """
    return _download(
        url,
        dest,
        sha256=sha256,
        md5=md5,
        progress=progress,
        chunk_size=chunk_size,
        timeout=timeout,
    )[0]


# ---------------------------------------------------------------------------
# extract


def _unsafe_member(name):
    """Why an archive member name may not be written, or None if it is safe."""
    if not name:
        return "it has an empty name"
    if name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name):
        return "it is an absolute path"
    if ".." in re.split(r"[/\\]", name):
        return "it climbs out with '..'"
    return None


#: Longest member name (characters) and path component an archive may hold.
MAX_MEMBER_NAME, MAX_COMPONENT = 1024, 255

#: Most bytes :func:`extract` writes by default (the datasets are far smaller).
MAX_EXTRACT_BYTES = 8 * 2**30

#: Bytes copied at a time while extracting.
_EXTRACT_CHUNK = 1 << 20


def _inside(root, path):
    """Whether ``path``, with every link in it resolved, lies inside the real folder ``root``."""
    try:
        Path(os.path.realpath(path)).relative_to(root)
    except ValueError:
        return False
    return True


def _refuse(archive, name, why):
    return FormatError(
        f"archive '{archive}' holds a member {str(name)[:200]!r} that would be written outside "
        f"the destination ({why}); nothing was extracted. Such an archive is unsafe: delete it."
    )


def _check_name(archive, name):
    why = _unsafe_member(name)
    if why is None and len(name) > MAX_MEMBER_NAME:
        why = f"its name is {len(name)} characters long, more than {MAX_MEMBER_NAME}"
    if why is None and any(len(part) > MAX_COMPONENT for part in re.split(r"[/\\]", name)):
        why = f"a part of its name is longer than {MAX_COMPONENT} characters"
    if why:
        raise _refuse(archive, name, why)


def _too_big(archive, total, max_bytes):
    return FormatError(
        f"archive '{archive}' unpacks to more than {max_bytes / 2**20:.0f} MiB "
        f"({total / 2**20:.0f} MiB or more): refused as a possible archive bomb. If you trust "
        "it, pass a larger max_bytes to extract."
    )


class _Writer:
    """Writes members below the real destination, never through a link, within a byte budget."""

    def __init__(self, archive, root, max_bytes):
        self.archive, self.root, self.max_bytes, self.written = archive, root, max_bytes, 0

    def _target(self, name):
        target = self.root.joinpath(*[p for p in re.split(r"[/\\]", name) if p not in ("", ".")])
        # The parent, with every existing link in it resolved, must be inside the
        # destination: a link already on disk must not carry a member out.
        if not _inside(self.root, target.parent) or target.is_symlink():
            raise _refuse(self.archive, name, "a link on disk leads out of the destination")
        return target

    def folder(self, name):
        target = self._target(name)
        target.mkdir(parents=True, exist_ok=True)
        if not _inside(self.root, target):
            raise _refuse(self.archive, name, "a link on disk leads out of the destination")

    def file(self, name, source):
        target = self._target(name)
        target.parent.mkdir(parents=True, exist_ok=True)
        if not _inside(self.root, target.parent):
            raise _refuse(self.archive, name, "a link on disk leads out of the destination")
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0)
        with os.fdopen(os.open(target, flags, 0o644), "wb") as out:
            while chunk := source.read(_EXTRACT_CHUNK):
                self.written += len(chunk)
                if self.written > self.max_bytes:
                    raise _too_big(self.archive, self.written, self.max_bytes)
                out.write(chunk)


def _write_members(archive, root, max_bytes, members, open_member):
    """Write checked members: the declared sizes against the budget first, then each one.

    ``members`` holds ``(name, is_folder, declared size, handle)``;
    ``open_member(handle)`` gives a file to read a member's bytes from.
    """
    declared = sum(size for _, is_dir, size, _ in members if not is_dir)
    if declared > max_bytes:
        raise _too_big(archive, declared, max_bytes)
    writer = _Writer(archive, root, max_bytes)
    for name, is_dir, _, handle in members:
        if is_dir:
            writer.folder(name)
        else:
            with open_member(handle) as source:
                writer.file(name, source)


def _extract_zip(archive, root, max_bytes):
    with zipfile.ZipFile(archive) as zf:
        infos = zf.infolist()
        for info in infos:
            _check_name(archive, info.filename)
            # A zip marks a symbolic link by the Unix mode in its external attributes.
            if (info.external_attr >> 16) & 0o170000 == 0o120000:
                raise _refuse(
                    archive,
                    info.filename,
                    "it is a link, which could point outside; "
                    "links are refused (the datasets hold none)",
                )
        _write_members(
            archive,
            root,
            max_bytes,
            [(i.filename, i.is_dir(), i.file_size, i) for i in infos],
            zf.open,
        )


def _extract_tar(archive, root, max_bytes):
    with tarfile.open(archive, "r:*") as tf:
        members = tf.getmembers()
        for m in members:
            _check_name(archive, m.name)
            if m.issym() or m.islnk():
                # Resolving a link chain is where extraction filters have been
                # bypassed (CVE-2025-4517): refuse links altogether.
                raise _refuse(
                    archive,
                    m.name,
                    f"it links to {m.linkname[:200]!r}, which could point "
                    "outside; links are refused (the datasets hold none)",
                )
            if not (m.isfile() or m.isdir()):
                raise _refuse(archive, m.name, "it is a device, a pipe or another special file")
        _write_members(
            archive,
            root,
            max_bytes,
            [(m.name, m.isdir(), m.size, m) for m in members],
            tf.extractfile,
        )


def _is_tar(path):
    try:
        with tarfile.open(path, "r:*"):
            return True
    except (tarfile.TarError, OSError, EOFError):
        return False


def extract(archive, dest, *, max_bytes=MAX_EXTRACT_BYTES):
    """Unpack a zip or tar archive (plain, gzip, bzip2 or xz) into ``dest``.

    The format is read from the file's content, not its name. Every member
    is checked before anything is written: absolute paths, ``..``
    components, names longer than :data:`MAX_MEMBER_NAME` characters (or a
    part longer than :data:`MAX_COMPONENT`), links of any kind (the
    datasets hold none, and resolving link chains is how extraction
    filters have been bypassed), device files and pipes make the whole
    archive be refused, as does a declared size above ``max_bytes``. Then
    each member is written by this function, not by ``tarfile`` or
    ``zipfile``: only below the real (links resolved) ``dest``, never
    through a link already on disk, and never more than ``max_bytes`` in
    all (a size that lies is caught while writing). This holds on every
    Python the package supports, whatever its ``tarfile`` filters do.

    Parameters
    ----------
    archive : str or os.PathLike
        The archive file.
    dest : str or os.PathLike
        The folder to unpack into (created).
    max_bytes : int
        Most bytes to write (default :data:`MAX_EXTRACT_BYTES`, 8 GiB).

    Returns
    -------
    pathlib.Path
        ``dest``.

    Raises
    ------
    InputError
        ``archive`` does not exist.
    FormatError
        The file is not a zip or tar archive, is damaged or truncated,
        holds a member that would escape ``dest``, or unpacks to more than
        ``max_bytes``.

    Examples
    --------
    >>> extract("cache/MPEG7dataset.zip", "raw/")  # doctest: +SKIP
    PosixPath('raw')
    """
    if not isinstance(archive, str | os.PathLike):
        raise InputError(f"archive must be a file path, got {type(archive).__name__}")
    archive = Path(archive)
    if not archive.is_file():
        raise InputError(f"archive '{archive}' does not exist or is not a file")
    max_bytes = check_int(max_bytes, "max_bytes", low=0)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    root = Path(os.path.realpath(dest))
    damaged = f"archive '{archive}' is damaged or truncated; delete it and download it again"
    try:
        if zipfile.is_zipfile(archive):
            _extract_zip(archive, root, max_bytes)
        elif _is_tar(archive):
            _extract_tar(archive, root, max_bytes)
        else:
            raise FormatError(
                f"'{archive}' is not a zip or tar archive (or is damaged): "
                "delete it and download it again"
            )
    except (zipfile.BadZipFile, tarfile.TarError, EOFError, zlib.error, lzma.LZMAError) as err:
        raise FormatError(f"{damaged} ({err})") from err
    except OSError as err:
        if isinstance(err, PermissionError | FileNotFoundError | IsADirectoryError):
            raise InputError(f"cannot unpack '{archive}' into '{dest}': {err}") from err
        # gzip and bz2 report corrupt streams as plain OSErrors.
        raise FormatError(f"{damaged} ({err})") from err
    return dest


# ---------------------------------------------------------------------------
# dataset specs


@dataclass(frozen=True)
class RemoteFile:
    """One file of a dataset, where it is and how to check it.

    Parameters
    ----------
    url : str
        Where the file is published.
    sha256, md5 : str, optional
        The published digests. Leave both out when none is published: the
        first download is then trusted and recorded (see :func:`fetch_dataset`).
    filename : str, optional
        Name in the cache; default: the last part of the URL's path.
    unpack : bool
        Whether the file is an archive to :func:`extract` (else it is placed
        as it is in the folder handed to the converter).
    checksum_source : str
        Where the published checksum was found, for ``SOURCE.txt``.
    """

    url: str
    sha256: str | None = None
    md5: str | None = None
    filename: str | None = None
    unpack: bool = True
    checksum_source: str = ""

    def __post_init__(self):
        _check_url(self.url, "RemoteFile.url")
        object.__setattr__(self, "sha256", _check_digest(self.sha256, "sha256"))
        object.__setattr__(self, "md5", _check_digest(self.md5, "md5"))
        if self.filename is not None and (
            not isinstance(self.filename, str)
            or not self.filename
            or PurePosixPath(self.filename).name != self.filename
            or self.filename in (".", "..")
        ):
            raise InputError(
                f"RemoteFile.filename must be a plain file name, got {self.filename!r}"
            )

    @property
    def name(self):
        """The file's name in the cache."""
        return self.filename or _filename_from_url(self.url)

    @property
    def published(self):
        """True when the spec carries a checksum for this file."""
        return self.sha256 is not None or self.md5 is not None


@dataclass(frozen=True)
class DatasetSpec:
    """A public dataset: its files, checksums, converter, licence and citation.

    Parameters
    ----------
    name : str
        Short name, also the cache sub-folder (letters, digits, ``_``, ``-``).
    home : str
        The dataset's public home page.
    files : sequence of RemoteFile
        The files to download.
    convert : callable
        ``convert(raw_dir, out_dir)``: reads the downloaded files (archives
        already unpacked) from ``raw_dir`` and writes PNGs into ``out_dir``.
    licence : str
        What the publisher says about use and redistribution.
    citation : str
        The reference to cite.
    notes : str
        What the converter does (polarity, sizes, names), for ``SOURCE.txt``.
    """

    name: str
    home: str
    files: tuple
    convert: Callable
    licence: str
    citation: str
    notes: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not re.match(r"^[A-Za-z0-9_-]+$", self.name):
            raise InputError(
                f"DatasetSpec.name must be letters, digits, '_' or '-', got {self.name!r}"
            )
        files = tuple(self.files)
        if not files or not all(isinstance(f, RemoteFile) for f in files):
            raise InputError("DatasetSpec.files must be a non-empty sequence of RemoteFile")
        names = [f.name for f in files]
        if len(set(names)) != len(names):
            raise InputError(f"DatasetSpec.files have clashing names in the cache: {names}")
        object.__setattr__(self, "files", files)
        if not callable(self.convert):
            raise InputError("DatasetSpec.convert must be a callable convert(raw_dir, out_dir)")

    @property
    def urls(self):
        """The URLs of the files, in order."""
        return tuple(f.url for f in self.files)


def default_cache():
    """The folder where downloads are kept between runs.

    ``$SKETCHSOUP_CACHE`` if set, else ``$XDG_CACHE_HOME/sketchsoup_nb/datasets``,
    else ``~/.cache/sketchsoup_nb/datasets``.
    """
    env = os.environ.get("SKETCHSOUP_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "sketchsoup_nb" / "datasets"


def _load_checksums(path):
    if not path.exists():
        return {}
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise FormatError(
            f"'{path}' is not a readable checksum record ({err}): fix or delete it "
            "(deleting it means the next downloads are trusted again on first use)"
        ) from err
    if not isinstance(record, dict):
        raise FormatError(f"'{path}' is not a checksum record (not a JSON object): delete it")
    return record


def _save_checksums(path, record):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _per_file(value, files, what):
    """Spread a ``url=``/``sha256=`` override (str or mapping by file name) over ``files``."""
    if value is None:
        return {}
    if isinstance(value, str):
        if len(files) != 1:
            raise InputError(
                f"{what} is a single value but the dataset has {len(files)} files: "
                f"give a mapping from file name ({', '.join(f.name for f in files)}) to {what}"
            )
        return {files[0].name: value}
    if isinstance(value, Mapping):
        unknown = set(value) - {f.name for f in files}
        if unknown:
            raise InputError(
                f"{what} names unknown files {sorted(unknown)}; the dataset's files are "
                f"{[f.name for f in files]}"
            )
        return dict(value)
    raise InputError(f"{what} must be a string or a mapping, got {type(value).__name__}")


def _place(src, dst):
    # A hard link costs nothing; a copy is the fallback across file systems.
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def _source_text(spec, records):
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"Dataset: {spec.name}",
        f"Home: {spec.home}",
        f"Downloaded and converted: {now}, by sketchsoup_nb (datasets_scripts/)",
        "",
    ]
    for f, digests, how in records:
        lines += [f"File: {f.name}", f"  URL: {f.url}", f"  SHA-256: {digests['sha256']}"]
        if f.md5:
            lines.append(f"  MD5: {f.md5}")
        lines += [f"  Checksum: {how}", ""]
    lines += ["Licence:", *_indent(spec.licence), "", "Citation:", *_indent(spec.citation)]
    if spec.notes:
        lines += ["", "Conversion:", *_indent(spec.notes)]
    return "\n".join(lines) + "\n"


def _indent(text):
    lines = []
    for line in text.strip().splitlines():
        lines += ["  " + part for part in textwrap.wrap(line, 86)] or [""]
    return lines


def fetch_dataset(spec, out, *, cache=None, progress=None, url=None, sha256=None):
    """Download a dataset's files, unpack them, convert them to PNGs in ``out``.

    Each file goes to ``<cache>/<spec.name>/`` (kept, so a second run
    downloads nothing), is checked against its published checksum, and is
    unpacked into a temporary folder that ``spec.convert`` reads. ``out``
    receives the PNGs and a ``SOURCE.txt`` with the URLs, the SHA-256 of
    every file, how it was checked, the licence note and the citation.

    When no checksum is published for a file (and none is given), the first
    successful download is trusted: its SHA-256 is recorded in
    ``<cache>/checksums.json`` under its URL and a note says so; later
    downloads of that URL must match the record.

    Parameters
    ----------
    spec : DatasetSpec
        The dataset.
    out : str or os.PathLike
        The folder to write the PNGs to (created; files of the same names are
        replaced).
    cache : str or os.PathLike, optional
        Where downloads are kept; default :func:`default_cache`.
    progress : None, True, callable or tqdm-like, optional
        Download progress, as in :func:`download`.
    url : str or mapping, optional
        Download from here instead of the published URL (a mirror, or a local
        server in tests). A string for a one-file dataset, else a mapping from
        file name to URL.
    sha256 : str or mapping, optional
        Expected SHA-256, replacing the published checksum(s) of the file(s);
        a string for a one-file dataset, else a mapping from file name.

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    InputError
        Bad arguments, or ``out`` is a file.
    FormatError
        A checksum mismatch, or an unreadable archive or file.
    SketchSoupError
        A network failure (the message names the URL and says what to do).

    Examples
    --------
    >>> fetch_dataset(spec, "data/mpeg7", progress=True)  # doctest: +SKIP
    PosixPath('data/mpeg7')
    """
    if not isinstance(spec, DatasetSpec):
        raise InputError(f"spec must be a DatasetSpec, got {type(spec).__name__}")
    if not isinstance(out, str | os.PathLike):
        raise InputError(f"out must be a folder path, got {type(out).__name__}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"out '{out}' is a file, not a folder: choose another path")
    cache = Path(cache) if cache is not None else default_cache()
    store = cache / spec.name
    checksums_path = cache / CHECKSUMS_FILE

    urls = _per_file(url, spec.files, "url")
    digests = _per_file(sha256, spec.files, "sha256")
    files = []
    for f in spec.files:
        if f.name in urls:
            f = replace(f, url=urls[f.name])
        if f.name in digests:
            f = replace(
                f,
                sha256=digests[f.name],
                md5=None,
                checksum_source="the caller (--sha256, sha256=)",
            )
        files.append(f)

    records = []
    for f in files:
        known = _load_checksums(checksums_path).get(f.url) if not f.published else None
        if known is not None and not (
            isinstance(known, dict) and re.match(r"^[0-9a-f]{64}$", str(known.get("sha256")))
        ):
            raise FormatError(
                f"'{checksums_path}' has a malformed entry for {f.url}: fix or delete that entry"
            )
        if f.published:
            names = " and ".join(
                _DIGEST_NAMES[a] for a, v in (("sha256", f.sha256), ("md5", f.md5)) if v
            )
            how = f"{names} verified; checksum from {f.checksum_source or 'the dataset spec'}"
            expected_sha = f.sha256
        elif known:
            expected_sha = known["sha256"]
            how = (
                "none is published; verified against the SHA-256 recorded on first use "
                f"({known.get('first_seen', 'date unknown')}) in {checksums_path}"
            )
        else:
            expected_sha = None
            how = ""
            # Nothing can vouch for a cached copy (it may come from another
            # URL): fetch this one afresh; a .part of it is still resumed.
            (store / f.name).unlink(missing_ok=True)
        try:
            _, got = _download(
                f.url, store / f.name, sha256=expected_sha, md5=f.md5, progress=progress
            )
        except FormatError as err:
            if known:
                raise FormatError(
                    f"{err} (The expected SHA-256 is the one recorded on first use in "
                    f"'{checksums_path}'; if the publisher changed the file on purpose, delete "
                    "its entry there.)"
                ) from None
            raise
        if not f.published and not known:
            today = datetime.date.today().isoformat()
            record = _load_checksums(checksums_path)
            record[f.url] = {
                "sha256": got["sha256"],
                "size": (store / f.name).stat().st_size,
                "first_seen": today,
            }
            _save_checksums(checksums_path, record)
            how = (
                "none is published; trusted on first use and recorded "
                f"({today}) in {checksums_path}"
            )
            _note(
                f"no checksum is published for {f.url}; trusting this first download and "
                f"recording its SHA-256 {got['sha256']} in '{checksums_path}'. Later "
                "downloads of this URL are checked against it."
            )
        records.append((f, got, how))

    store.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=store, prefix="unpacked-") as tmp:
        raw = Path(tmp)
        for f, _, _ in records:
            if f.unpack:
                extract(store / f.name, raw)
            else:
                _place(store / f.name, raw / f.name)
        out.mkdir(parents=True, exist_ok=True)
        spec.convert(raw, out)
    (out / "SOURCE.txt").write_text(_source_text(spec, records), encoding="utf-8")
    return out


# ---------------------------------------------------------------------------
# image helpers shared by the converters


def _read(path, pil_mode):
    """One image file as 8-bit grey or BGR: GIF through Pillow, the rest through io.read_image."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        # OpenCV has no GIF decoder; Pillow maps palette indices to colours.
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(path) as im:
                im.seek(0)
                image = np.asarray(im.convert(pil_mode), dtype=np.uint8)
        except (OSError, UnidentifiedImageError, ValueError) as err:
            raise FormatError(f"cannot read the GIF '{path}': {err}") from err
        return np.ascontiguousarray(image[..., ::-1] if image.ndim == 3 else image)
    # The package's reader: sized before decoding, decoder messages in the error.
    try:
        image = to_uint8(read_image(path, mode="grey" if pil_mode == "L" else "rgb"))
    except InputError as err:
        raise FormatError(str(err)) from None
    return np.ascontiguousarray(image[..., ::-1] if image.ndim == 3 else image)


def read_gray(path):
    """Read an image file as 8-bit grey.

    Raises
    ------
    FormatError
        The file cannot be decoded.
    """
    return _read(path, "L")


def read_color(path):
    """Read an image file as 8-bit BGR (cv2's channel order).

    Raises
    ------
    FormatError
        The file cannot be decoded.
    """
    return _read(path, "RGB")


def white_on_black(gray, *, name="image"):
    """Binarise a silhouette to foreground 255 on background 0.

    The threshold is half-way between the darkest and the brightest grey, so
    masks stored as 0/1, 0/16 or 0/255 (and JPEG masks with ringing) all
    binarise the same way. The background is the colour that covers most of
    the image border: an original stored black on white is inverted.

    Parameters
    ----------
    gray : ndarray, uint8 (H, W)
        The silhouette.
    name : str
        The file, for messages.

    Returns
    -------
    mask : ndarray, uint8 (H, W)
        255 on the shape, 0 elsewhere.
    inverted : bool
        Whether the original had a bright background.

    Raises
    ------
    FormatError
        The image has one grey level only (no shape to find).
    """
    gray = np.asarray(gray)
    lo, hi = int(gray.min()), int(gray.max())
    if lo == hi:
        raise FormatError(f"{name} is blank (every pixel is {lo}): there is no shape in it")
    bright = gray > (lo + hi) / 2
    border = np.concatenate([bright[0], bright[-1], bright[1:-1, 0], bright[1:-1, -1]])
    inverted = bool(border.mean() > 0.5)
    if inverted:
        bright = ~bright
    return bright.astype(np.uint8) * 255, inverted


def fit_longest_side(image, max_side, *, interpolation=cv2.INTER_AREA):
    """Shrink ``image`` so that its longest side is at most ``max_side`` (never enlarges)."""
    if not max_side:
        return image
    h, w = image.shape[:2]
    scale = max_side / max(h, w)
    if scale >= 1:
        return image
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.resize(image, size, interpolation=interpolation)


def write_png(path, image):
    """Write ``image`` (uint8 grey or BGR) as PNG, creating the folder.

    Raises
    ------
    InputError
        The file cannot be written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok = False
    with contextlib.suppress(cv2.error):
        ok = cv2.imwrite(str(path), image)
    if not ok:
        raise InputError(f"could not write '{path}': check that its folder is writable")
    return path


# ---------------------------------------------------------------------------
# the scripts' shared command line


def script_parser(spec_name, description):
    """The argument parser every ``datasets_scripts/*.py`` starts from.

    Options: ``--out`` (required), ``--cache``, ``--url``, ``--sha256``,
    ``--quiet``. A script adds its own before parsing.
    """
    parser = argparse.ArgumentParser(prog=f"{spec_name}.py", description=description)
    parser.add_argument("--out", required=True, type=Path, help="folder to write the PNGs to")
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="where downloads are kept between runs (default: $SKETCHSOUP_CACHE, else "
        "~/.cache/sketchsoup_nb/datasets); checksums.json there holds the checksums "
        "recorded on first use",
    )
    parser.add_argument(
        "--url", default=None, help="download from this URL instead of the published one"
    )
    parser.add_argument(
        "--sha256",
        default=None,
        help="expected SHA-256 of the download; replaces the published checksum",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def run_script(spec, args):
    """Run :func:`fetch_dataset` for a script and turn errors into an exit code.

    Parameters
    ----------
    spec : DatasetSpec
        The dataset.
    args : argparse.Namespace
        From :func:`script_parser`: ``out``, ``cache``, ``url``, ``sha256``, ``quiet``.

    Returns
    -------
    int
        0 on success, 1 after printing the error to stderr.
    """
    try:
        out = fetch_dataset(
            spec,
            args.out,
            cache=args.cache,
            progress=None if args.quiet else True,
            url=args.url,
            sha256=args.sha256,
        )
    except SketchSoupError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(f"{spec.name}: wrote {out} (provenance in {out / 'SOURCE.txt'})")
    return 0
