"""File output and input checks: atomic writes, output paths checked before any work, and the
declared sizes of an ``.npz`` archive's arrays read from their headers before anything inflates.

An atomic write leaves a result file either complete or absent. Its temporary file is created
with mode 0666 less the process's umask (the kernel applies it), so results get the same
permissions as any file the user's shell would create.
"""

from __future__ import annotations

import os
import secrets
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import IO

from ecaaf.errors import InputError


def atomic_write(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Write through ``write(fh)`` into a temporary file beside ``path``, then rename it into place.

    An exception in ``write`` leaves no file behind (and an existing file untouched).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.part"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
            break
        except FileExistsError:  # another writer's temporary file: draw another name
            continue
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    atomic_write(path, lambda fh: fh.write(data))


def _creatable_dir(d: Path, what: str) -> None:
    """``d`` is a writable directory, or can be created: its first existing ancestor is a
    writable directory (not a regular file)."""
    probe = d
    while not probe.exists():
        if probe.is_symlink():  # a dangling link: mkdir would fail on it
            raise InputError(f"{what} {d}: {probe} is a broken symbolic link")
        parent = probe.parent
        if parent == probe:
            break
        probe = parent
    if probe.exists() and not probe.is_dir():
        raise InputError(f"{what} {d}: {probe} is a file, not a directory")
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{what} {d}: {probe} is not writable")


def check_output_file(path: str | Path, what: str = "output file") -> Path:
    """Check, before any work, that a file can be written at ``path``: not a directory, not
    below a regular file, its directory writable or creatable. Returns ``path`` as a Path."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p} is a directory")
    _creatable_dir(p.parent, what)
    return p


def check_output_dir(path: str | Path, what: str = "output directory") -> Path:
    """Check, before any work, that ``path`` is a writable directory or can be created as one."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{what} {p} is a file")
    _creatable_dir(p, what)
    return p


#: What reading a damaged or foreign ``.npz`` archive can raise (numpy, zipfile, zlib; EOFError
#: for a truncated member), for loaders that turn them into one :class:`InputError` line.
NPZ_READ_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    KeyError,
    ValueError,
    TypeError,
    EOFError,
    zipfile.BadZipFile,
    zlib.error,
    RuntimeError,
)


def npz_declared_arrays(
    path: str | Path, what: str = "a readable .npz archive"
) -> dict[str, tuple[tuple[int, ...], str, int]]:
    """Per array of an ``.npz`` archive: (shape, dtype string, bytes it inflates to), read from
    each member's ``.npy`` header without reading its data.

    Raises :class:`InputError` "``path``: not ``what`` (why)" for a file that is not such an
    archive (a member that is not an ``.npy``, a header numpy cannot read, an object dtype that
    would need a pickle).
    """
    import numpy as np

    p = Path(path)
    out: dict[str, tuple[tuple[int, ...], str, int]] = {}
    try:
        with zipfile.ZipFile(p) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise InputError(f"{p}: not {what} (member {info.filename!r} is not a .npy array)")
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                    elif version in ((2, 0), (3, 0)):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                    else:
                        raise InputError(
                            f"{p}: not {what} (member {info.filename!r} has npy format {version})"
                        )
                if dtype.hasobject:
                    raise InputError(f"{p}: not {what} (member {info.filename!r} holds Python objects)")
                n = 1
                for s in shape:
                    n *= int(s)
                out[info.filename.removesuffix(".npy")] = (
                    tuple(int(s) for s in shape),
                    dtype.str,
                    n * dtype.itemsize,
                )
    except InputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, RuntimeError) as err:
        raise InputError(f"{p}: not {what} ({type(err).__name__}: {err})") from None
    return out
