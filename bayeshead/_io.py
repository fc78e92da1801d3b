"""Atomic file writing: a temp file in the same folder, then ``os.replace``.

A reader never sees a half-written file, and a writer killed mid-way leaves
the previous version intact (a killed writer may leave its hidden temp file,
``.NAME.*``, beside the output). Errors name the destination, never the temp
file, and outputs are checked before any work is done
(:func:`check_output_file`, :func:`check_output_dir`).

Missing parent folders of an output are created (like ``mkdir -p``), but
only when the output itself is written: the checks only make sure that the
nearest existing ancestor is a writable folder, and a write that fails
removes the folders it created, so a failed command leaves nothing behind.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import sys
import tempfile
from pathlib import Path

from bayeshead._errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _default_mode(path: Path, *, directory: bool) -> None:
    """Give a temp file/folder the permissions a plain open()/mkdir() would (mkstemp uses 0600)."""
    with contextlib.suppress(OSError):
        os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _nearest_folder(path: Path) -> Path:
    """The nearest existing ancestor of ``path`` (its parent if that exists), which must be a folder."""
    folder = _parent(path)
    while not folder.exists():
        if folder.is_symlink():  # a dangling link: makedirs cannot go through it
            raise InputError(f"{path}: output folder {folder} is a broken link")
        up = _parent(folder)
        if up == folder:  # pragma: no cover - a missing root
            break
        folder = up
    if not folder.is_dir():
        raise InputError(f"{path}: output folder {folder} is a file, not a folder")
    return folder


def _make_parents(path: Path) -> tuple[Path, list[Path]]:
    """Create the missing parent folders of ``path``; returns the parent and the folders created (outermost first)."""
    parent = _parent(path)
    _nearest_folder(path)
    created = []
    for folder in reversed([parent, *parent.parents]):
        if folder.exists():
            continue
        try:
            os.mkdir(folder)
        except FileExistsError:
            if not folder.is_dir():
                _remove_folders(created)
                raise InputError(f"{path}: output folder {folder} is a file, not a folder") from None
            continue
        except OSError as exc:
            _remove_folders(created)
            raise InputError(f"{path}: cannot create the output folder {folder} ({exc.strerror or exc})") from None
        created.append(folder)
    return parent, created


def _remove_folders(created: list[Path]) -> None:
    """Undo :func:`_make_parents` (innermost first; a folder something else wrote into stays)."""
    for folder in reversed(created):
        with contextlib.suppress(OSError):
            os.rmdir(folder)


def _check_folder(path: Path) -> Path:
    """The nearest existing folder ``path`` would go into, which must accept new files (nothing is created)."""
    folder = _nearest_folder(path)
    try:  # os.access is no guide for root or read-only mounts: try it
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=folder)
    except OSError as exc:
        raise InputError(f"{path}: cannot write in {folder} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    return folder


def check_output_file(path, *, force: bool = False) -> Path:
    """Raise :class:`InputError` unless ``path`` can be written as a new file.

    Called before the work that produces the output, so a bad path fails fast
    and leaves nothing behind. With ``force`` an existing file may be replaced.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a file")
    if path.exists() and not force:
        raise InputError(f"{path}: output exists; use --force to overwrite")
    _check_folder(path)
    return path


def check_output_dir(path, *, force: bool = False) -> Path:
    """Raise :class:`InputError` unless ``path`` can be written as an output folder.

    An existing empty folder is fine; a non-empty one needs ``force``; a file is never replaced.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: output exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise InputError(f"{path}: output folder exists and is not empty; use --force to overwrite")
    _check_folder(path)
    return path


def _naming(exc: OSError, tmp: Path, path: Path) -> OSError:
    """``exc`` naming the destination instead of the temporary path (or nothing)."""
    name = None if exc.filename is None else os.fspath(exc.filename)
    t = os.fspath(tmp)
    if name is not None and name != t and not name.startswith(t + os.sep):
        return exc
    new = os.fspath(path) + ("" if name is None else name[len(t):])
    return OSError(exc.errno, exc.strerror or str(exc), new)


def _fsync(path: Path) -> None:
    """Flush a finished temp file to disk before it replaces the output (power-loss safety)."""
    with contextlib.suppress(OSError), open(path, "rb") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path, *, force: bool = True, suffix: str | None = None):
    """Yield a temporary path beside ``path``; move it onto ``path`` on success.

    Parameters
    ----------
    path : path-like
        Final destination.
    force : bool
        If False and ``path`` exists, raise :class:`InputError` before writing.
    suffix : str, optional
        Suffix of the temporary file (some writers dispatch on the extension);
        defaults to the destination's suffix.

    Raises
    ------
    InputError
        ``path`` is a folder, exists (without ``force``), or its folder is
        missing or not writable.
    OSError
        Writing failed (e.g. a full disk); the message names ``path``.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a file")
    if path.exists() and not force:
        raise InputError(f"{path}: output exists; use --force to overwrite")
    parent, created = _make_parents(path)
    if suffix is None:
        suffix = path.suffix
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=parent)
    except OSError as exc:
        _remove_folders(created)
        raise InputError(f"{path}: cannot write in {parent} ({exc.strerror or exc})") from None
    os.close(fd)
    tmp = Path(tmp)
    _default_mode(tmp, directory=False)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        _remove_folders(created)
        if isinstance(exc, OSError):
            renamed = _naming(exc, tmp, path)
            if renamed is not exc:
                raise renamed from exc
        raise


def write_text(path, text: str, *, force: bool = True, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path, force=force) as tmp:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)


def write_text_chunks(path, chunks, *, force: bool = True, encoding: str = "utf-8") -> None:
    """Write the strings of ``chunks`` (an iterable) to ``path`` atomically, one after the other.

    For long outputs made piece by piece (e.g. 30 minutes of motion): the
    text is never held whole.
    """
    with atomic_path(path, force=force) as tmp:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            for chunk in chunks:
                fh.write(chunk)


def write_bytes(path, data, *, force: bool = True) -> None:
    """Write ``data`` (bytes-like) to ``path`` atomically."""
    with atomic_path(path, force=force) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``).

    Returns False where the system or file system cannot, so the caller falls
    back to two renames (with a moment in which the destination is missing).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))


@contextlib.contextmanager
def atomic_dir(path, *, force: bool = False):
    """Yield a temporary folder beside ``path``; it replaces ``path`` on success.

    With ``force=False`` an existing non-empty ``path`` is an error. On failure
    the temporary folder is removed and ``path`` is left as it was. An existing
    folder is swapped out atomically where the system allows (Linux).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: output exists and is not a folder")
    if path.exists() and any(path.iterdir()) and not force:
        raise InputError(f"{path}: output folder exists and is not empty; use --force to overwrite")
    parent, created = _make_parents(path)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        _remove_folders(created)
        raise InputError(f"{path}: cannot write in {parent} ({exc.strerror or exc})") from None
    _default_mode(tmp, directory=True)
    try:
        yield tmp
        for p in tmp.rglob("*"):
            if p.is_file():
                _fsync(p)
        if path.exists():
            if _exchange(tmp, path):
                shutil.rmtree(tmp, ignore_errors=True)  # now the previous version
            else:
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=parent))
                os.replace(path, old / "d")
                os.replace(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_folders(created)
        if isinstance(exc, OSError):
            renamed = _naming(exc, tmp, path)
            if renamed is not exc:
                raise renamed from exc
        raise
