"""Bounded reads of input files: every reader of a file a user names (scenario, vehicle, system,
thruster, sweep and results files, SSP archives and their members) goes through :func:`open_regular`.

A path that is a directory, a FIFO or a device (``/dev/zero``), a file over the size limit, text that is
not UTF-8, TOML nested too deeply, a zip member that is damaged (bad CRC, encrypted, an unknown
compression method) or larger than its limit (by its declared and by its actual size) is an
:class:`InputFileError` whose message says which; the caller prefixes the file name. A FIFO is opened
without blocking and refused, so no reader ever waits on one.
"""

from __future__ import annotations

import os
import re
import stat
import tomllib
import zipfile
import zlib

from .errors import SubcontactError

__all__ = ["InputFileError", "open_regular", "read_bounded", "parse_toml", "load_toml", "clip", "TEXT_LIMIT",
           "MAX_DEPTH", "check_depth", "key_depth", "open_zip", "member_info", "read_member", "extract_member",
           "FMU_LIMIT", "MODEL_DESCRIPTION_LIMIT"]

#: scenario and vehicle files are a few kB; 1 MiB leaves room and bounds memory and parse time
TEXT_LIMIT = 1 << 20
#: an FMU file (ours are a few MB; a user's with its Python or binaries bundled can be large)
FMU_LIMIT = 1 << 30
#: an FMU's modelDescription.xml
MODEL_DESCRIPTION_LIMIT = 64 << 20
#: tables nested deeper than this (dotted keys or [a.b.c] headers) are refused; a scenario needs 4
MAX_DEPTH = 64


class InputFileError(SubcontactError, ValueError):
    """An input file cannot be read as asked: the message is the reason (without the file name)."""


def clip(text, limit: int = 160) -> str:
    """str(text) shortened to about ``limit`` characters (for echoing user values in error messages)."""
    s = str(text)
    if len(s) <= limit:
        return s
    return f"{s[: limit // 2]}...{s[-(limit // 4):]} ({len(s)} characters)"


def open_regular(path, limit: int = TEXT_LIMIT):
    """A regular file of at most ``limit`` bytes, open for binary reading (a seekable file object: close
    it, or use it in a ``with``). Never blocks: a FIFO is opened non-blocking and refused."""
    try:
        fd = os.open(os.fspath(path), os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputFileError("file not found") from None
    except IsADirectoryError:
        raise InputFileError("is a directory, not a file") from None
    except OSError as exc:
        raise InputFileError(f"cannot open: {exc.strerror}") from None
    except ValueError:   # os.open: "embedded null byte"
        raise InputFileError("cannot open: the path contains a NUL character") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise InputFileError("is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            kind = "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device" if (
                stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)) else "a socket or special file"
            raise InputFileError(f"is {kind}, not a regular file")
        if st.st_size > limit:
            raise InputFileError(f"is {st.st_size} bytes, more than the {limit}-byte limit for this kind of file")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except OSError as exc:
        os.close(fd)
        raise InputFileError(f"cannot read: {exc.strerror}") from None
    except BaseException:
        os.close(fd)
        raise


def read_bounded(path, limit: int = TEXT_LIMIT) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (also when it grows while being read)."""
    with open_regular(path, limit) as fh:
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise InputFileError(f"cannot read: {exc.strerror}") from None
    if len(data) > limit:
        raise InputFileError(f"is more than the {limit}-byte limit for this kind of file")
    return data


# ------------------------------------------------------------------------------------------------
# zip archives (SSP archives, FMUs) and their members

#: what zipfile and the decompressors raise for a damaged archive or member
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, NotImplementedError,
               RuntimeError, ValueError, OSError)


def _zip_reason(exc: BaseException) -> str:
    if isinstance(exc, RuntimeError) and "encrypted" in str(exc):
        return "is encrypted (password-protected members are not supported)"
    if isinstance(exc, NotImplementedError):
        return f"uses a compression method that is not supported ({exc})"
    if isinstance(exc, OSError) and exc.strerror:
        return f"cannot be read: {exc.strerror}"
    return f"is damaged ({clip(exc, 200) or type(exc).__name__})"


class _OwnedZip(zipfile.ZipFile):
    """A ZipFile that closes the file object it was opened on (ZipFile leaves a passed file open)."""

    def __init__(self, fh):
        self._owned = fh
        super().__init__(fh)

    def close(self):
        try:
            super().close()
        finally:
            self._owned.close()


def open_zip(path, limit: int) -> zipfile.ZipFile:
    """A zip archive in a regular file of at most ``limit`` bytes (InputFileError: not regular, too
    large, not a zip archive or its directory damaged)."""
    fh = open_regular(path, limit)
    try:
        return _OwnedZip(fh)
    except zipfile.BadZipFile:
        fh.close()
        raise InputFileError("not a zip archive") from None
    except _ZIP_ERRORS as exc:
        fh.close()
        raise InputFileError(f"not a readable zip archive: {_zip_reason(exc)}") from None


def member_info(z: zipfile.ZipFile, name: str, limit: int) -> zipfile.ZipInfo:
    """The entry of a member that can be read: a file (not a directory), not encrypted, declaring at
    most ``limit`` bytes (InputFileError naming it otherwise)."""
    try:
        info = z.getinfo(name)
    except KeyError:
        raise InputFileError(f"member {clip(name, 200)!r} is not in the archive") from None
    if info.is_dir():
        raise InputFileError(f"member {clip(name, 200)!r} is a directory, not a file")
    if info.flag_bits & 0x1:
        raise InputFileError(f"member {clip(name, 200)!r} is encrypted (password-protected members are not "
                             f"supported)")
    if info.file_size > limit:
        raise InputFileError(f"member {clip(name, 200)!r} declares {info.file_size} bytes, more than the "
                             f"{limit}-byte limit for this kind of file")
    return info


def _copy_member(z: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int, write) -> int:
    """Decompress one member into ``write`` in chunks, at most ``limit`` bytes whatever its header says;
    the CRC is checked at its end (zipfile)."""
    total = 0
    try:
        with z.open(info) as src:
            while True:
                b = src.read(1 << 20)
                if not b:
                    break
                total += len(b)
                if total > limit:
                    raise InputFileError(f"member {clip(info.filename, 200)!r} is more than the {limit}-byte "
                                         f"limit for this kind of file (its header says {info.file_size})")
                write(b)
    except InputFileError:
        raise
    except _ZIP_ERRORS as exc:
        raise InputFileError(f"member {clip(info.filename, 200)!r} {_zip_reason(exc)}") from None
    return total


def read_member(z: zipfile.ZipFile, name: str, limit: int) -> bytes:
    """The bytes of one member of an open archive, bounded by ``limit`` (InputFileError naming it)."""
    chunks: list[bytes] = []
    _copy_member(z, member_info(z, name, limit), limit, chunks.append)
    return b"".join(chunks)


def extract_member(z: zipfile.ZipFile, name: str, dest, limit: int) -> None:
    """One member of an open archive written to the file ``dest`` (streamed, bounded by ``limit``; a
    partial file is removed on failure)."""
    info = member_info(z, name, limit)
    tmp = f"{os.fspath(dest)}.part-{os.getpid()}"
    try:
        with open(tmp, "wb") as out:
            _copy_member(z, info, limit, out.write)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


#: strings and comments, whose dots are not key separators (multi-line strings first)
_NOT_KEYS = re.compile(r'"""(?:\\.|[^\\])*?"""|\'\'\'.*?\'\'\'|"(?:\\.|[^"\\\n])*"|\'[^\'\n]*\'|#[^\n]*', re.S)
#: where a key (or a value) starts: a dotted key lies between two of these
_KEY_BOUNDS = re.compile(r"[\n\[\]{},=]")


def key_depth(text: str) -> int:
    """An upper bound of the number of parts of the longest dotted key in a TOML text (dots outside
    strings and comments between two of ``[ ] { } , = newline``; a number or date has at most one),
    found in linear time: tomllib's time grows with the square of a dotted key's length."""
    bare = _NOT_KEYS.sub('""', text)
    return 1 + max((seg.count(".") for seg in _KEY_BOUNDS.split(bare)), default=0)


def parse_toml(text: str) -> dict:
    """tomllib.loads with every failure as InputFileError (syntax, nesting, dotted keys of more than
    MAX_DEPTH parts, 4300-digit integers)."""
    if key_depth(text) > MAX_DEPTH:
        raise InputFileError(f"a dotted key of more than {MAX_DEPTH} parts; no scenario needs more than a few")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"not valid TOML: {exc}") from None
    except RecursionError:
        raise InputFileError("not valid TOML: nested too deeply") from None
    except ValueError as exc:   # e.g. an integer beyond Python's int-to-str digit limit
        raise InputFileError(f"not valid TOML: {clip(exc)}") from None


#: the parses of small files' texts (a sweep loads the same scenario and vehicle files for every point)
_PARSED: dict[str, dict] = {}


def _copy(x):
    """A TOML document's containers copied (dicts and lists; the values in them are immutable), without
    recursion (a document's depth is bounded by :func:`check_depth`, but copying must not depend on it)."""
    if type(x) is not dict and type(x) is not list:
        return x
    root = {} if type(x) is dict else []
    stack = [(x, root)]
    while stack:
        src, dst = stack.pop()
        for k, v in (src.items() if type(src) is dict else enumerate(src)):
            if type(v) is dict or type(v) is list:
                c = {} if type(v) is dict else []
                stack.append((v, c))
                v = c
            if type(dst) is dict:
                dst[k] = v
            else:
                dst.append(v)
    return root


def check_depth(doc, limit: int = MAX_DEPTH) -> None:
    """InputFileError when tables or arrays nest deeper than ``limit`` (walked without recursion): every
    reader after this one may recurse over the document."""
    stack = [(doc, 0)]
    while stack:
        x, d = stack.pop()
        if d > limit:
            raise InputFileError(f"tables or arrays nested more than {limit} levels deep (e.g. a dotted key of "
                                 f"more than {limit} parts); no scenario needs more than a few")
        for v in (x.values() if type(x) is dict else x):
            if type(v) is dict or type(v) is list:
                stack.append((v, d + 1))


def load_toml(path, limit: int = TEXT_LIMIT) -> dict:
    """Parse a bounded, UTF-8 TOML file (the file is read every time; the parse of a text seen before,
    up to 64 KiB, is reused: a new copy, which the caller may change)."""
    raw = read_bounded(path, limit)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    if len(text) > 65536:
        parsed = parse_toml(text)
        check_depth(parsed)
        return parsed
    cached = _PARSED.get(text)
    if cached is None:
        cached = parse_toml(text)
        check_depth(cached)
        if len(_PARSED) >= 64:
            _PARSED.clear()
        _PARSED[text] = cached
    return _copy(cached)
