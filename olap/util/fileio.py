"""Small I/O helpers: TOML reading with line-numbered errors, atomic writes."""
from __future__ import annotations

import contextlib
import os
import tempfile
import tomllib
from pathlib import Path

from ..errors import OlapError


BOMS = ((b"\xff\xfe\x00\x00", "UTF-32 (little-endian)"), (b"\x00\x00\xfe\xff", "UTF-32 (big-endian)"),
        (b"\xff\xfe", "UTF-16 (little-endian)"), (b"\xfe\xff", "UTF-16 (big-endian)"))


def read_text(path, error=OlapError) -> str:
    """The text of a UTF-8 file (a UTF-8 byte-order mark is dropped). Anything else is one
    ``error`` naming the file and what it is instead: UTF-16 or UTF-32 (an export of a Windows
    program: by its byte-order mark, or the zero bytes between ASCII characters), binary data
    (zero bytes), or another 8-bit encoding (the first byte that is not UTF-8, by line); with
    how to fix it (save as UTF-8)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    fix = "save it as UTF-8 (plain text)"
    for bom, name in BOMS:
        if data.startswith(bom):
            raise error(f"{path}: the file is {name} text, not UTF-8; {fix}")
    head = data[:4096]
    if len(head) >= 4 and head.count(b"\x00") >= len(head) // 3:
        odd, even = head[1::2].count(b"\x00"), head[0::2].count(b"\x00")
        if max(odd, even) >= len(head) // 3:  # every other byte zero: ASCII in UTF-16
            order = "little" if odd > even else "big"
            raise error(f"{path}: the file is UTF-16 ({order}-endian, no byte-order mark) "
                        f"text, not UTF-8; {fix}")
    zero = data.find(b"\x00")
    if zero >= 0:
        raise error(f"{path}: not a text file (binary data: a zero byte at offset {zero}); "
                    f"expected UTF-8 text")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise error(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} on line {line} is "
                    f"not UTF-8: Latin-1 or Windows-1252, or binary data?); {fix}") from None


def read_toml(path, error=OlapError) -> dict:
    """Parse a TOML file (UTF-8: ``read_text``); syntax errors name the file and line."""
    path = Path(path)
    text = read_text(path, error)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: TOML syntax error: {exc}") from None


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    An exception (or Ctrl-C) inside the block removes the temporary file, so ``path`` is either
    the old file or the complete new one, never half a file.
    An ``OSError`` (folder not writable, a file where the folder should be, disk full) becomes
    an ``OlapError`` naming ``path``.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.",
                                   suffix=suffix or path.suffix or ".tmp", dir=path.parent)
    except (FileExistsError, NotADirectoryError) as exc:  # a file where a folder should be
        blocker = next((p for p in (path.parent, *path.parent.parents) if p.is_file()),
                       path.parent)
        raise OlapError(f"{path}: cannot write ({blocker} is a file, not a folder)") from exc
    except OSError as exc:
        raise OlapError(f"{path}: cannot write ({_reason(exc)})") from exc
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it owner-only; give the usual mode
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OlapError(f"{path}: cannot write ({_reason(exc)})") from exc
        raise


def _reason(exc: OSError) -> str:
    if exc.strerror and exc.filename:
        return f"{exc.strerror}: {exc.filename}"
    return exc.strerror or str(exc)


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def check_writable(folder) -> None:
    """Raise ``OlapError`` now if files cannot be written into ``folder``, so that a long
    solve does not end on an unwritable output. Nothing is left behind: the folder, or the
    first of its parents that exists, must be a folder a file can be created in (tried with
    a temporary file, removed at once: permission bits do not tell, e.g. for root, nor for
    /proc or a read-only mount)."""
    folder = Path(folder)
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise OlapError(f"{folder}: cannot write ({probe} is a file, not a folder)")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".olap-write-check.", dir=probe)
    except OSError as exc:
        raise OlapError(f"{folder}: cannot write ({exc.strerror or exc}: {probe})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def check_file_writable(path) -> None:
    """``check_writable`` for the folder of a file ``path``, and ``path`` must not be a
    folder."""
    path = Path(path)
    if path.is_dir():
        raise OlapError(f"{path}: cannot write (a folder of that name is in the way)")
    check_writable(path.parent)
