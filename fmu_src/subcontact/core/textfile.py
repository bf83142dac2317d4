"""Bounded reads of small input files (scenario, vehicle and results files).

A path that is a directory, a FIFO or a device (``/dev/zero``), a file over the size limit, text that is
not UTF-8 or TOML nested too deeply is a :class:`InputFileError` whose message says which; the caller
prefixes the file name. A FIFO is opened without blocking and refused.
"""

from __future__ import annotations

import os
import stat
import tomllib

__all__ = ["InputFileError", "read_bounded", "parse_toml", "load_toml", "clip", "TEXT_LIMIT"]

#: scenario and vehicle files are a few kB; 1 MiB leaves room and bounds memory and parse time
TEXT_LIMIT = 1 << 20


class InputFileError(ValueError):
    """An input file cannot be read as asked: the message is the reason (without the file name)."""


def clip(text, limit: int = 160) -> str:
    """str(text) shortened to about ``limit`` characters (for echoing user values in error messages)."""
    s = str(text)
    if len(s) <= limit:
        return s
    return f"{s[: limit // 2]}...{s[-(limit // 4):]} ({len(s)} characters)"


def read_bounded(path, limit: int = TEXT_LIMIT) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes."""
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
        chunks, total = [], 0
        while True:
            b = os.read(fd, 1 << 16)
            if not b:
                break
            total += len(b)
            if total > limit:
                raise InputFileError(f"is more than the {limit}-byte limit for this kind of file")
            chunks.append(b)
        return b"".join(chunks)
    except OSError as exc:
        raise InputFileError(f"cannot read: {exc.strerror}") from None
    finally:
        os.close(fd)


def parse_toml(text: str) -> dict:
    """tomllib.loads with every failure as InputFileError (syntax, nesting, 4300-digit integers)."""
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
    """A TOML document's containers copied (dicts and lists; the values in them are immutable)."""
    if type(x) is dict:
        return {k: _copy(v) for k, v in x.items()}
    if type(x) is list:
        return [_copy(v) for v in x]
    return x


def load_toml(path, limit: int = TEXT_LIMIT) -> dict:
    """Parse a bounded, UTF-8 TOML file (the file is read every time; the parse of a text seen before,
    up to 64 KiB, is reused: a new copy, which the caller may change)."""
    raw = read_bounded(path, limit)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    if len(text) > 65536:
        return parse_toml(text)
    parsed = _PARSED.get(text)
    if parsed is None:
        parsed = parse_toml(text)
        if len(_PARSED) >= 64:
            _PARSED.clear()
        _PARSED[text] = parsed
    return _copy(parsed)
