"""Files that survive interrupts: atomic writes and append-only JSON-lines results.

Every file the project writes (solutions, figures, results tables, JSON-lines logs of
sweeps, benchmarks and training) goes through this module, so that an interrupt
(Ctrl-C, a kill, a full disk) at any moment leaves either the previous good file or the
new complete one, never a torn one:

* :func:`atomic_path` - a temporary path in the target's folder, fsynced and renamed
  over the target (``os.replace``) on success, removed on any exception;
  :func:`atomic_write_bytes` / :func:`atomic_write_text` on top of it;
  :func:`save_figure` - a figure's folder made and the figure saved atomically.
* :func:`append_jsonl` - one complete JSON line per call, written with a single
  ``os.write`` on an ``O_APPEND`` descriptor and fsynced: readers see whole lines.
* :func:`read_jsonl` - the records of a JSON-lines file; a torn last line (the trace of
  an interrupted writer) is skipped with a warning and optionally removed; an invalid
  line before the last is an error naming the file and the line.
* :func:`json_safe` / :func:`dumps_strict` - values made strict JSON (no ``NaN``).
* :func:`check_writable_dir` - an output folder checked before long work starts.
* :func:`safe_name` - a name that becomes a file name (car, case, sweep, label), checked
  once here; :func:`inside` - an output path resolved and asserted under its folder.
* :func:`folder_lock` - one writer per output folder at a time (``fcntl.flock`` on
  ``DIR/.f1-marl.lock``, the holder's pid in it).
* An ``OSError`` while writing (a full disk, errno 28) is an
  :class:`~f1_marl.errors.OutputPathError` naming the target file; the previous file
  is kept.

Durability costs an fsync per write (measured on the 2-core sandbox: about 6 ms per
JSON line, 20 ms of a 24 ms solution save): write results, not per-step logs.
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import secrets
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from f1_marl.errors import InvalidParameterError, OutputPathError, ResultsFileError

__all__ = [
    "append_jsonl",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_writable_dir",
    "dumps_strict",
    "file_part",
    "folder_lock",
    "inside",
    "json_safe",
    "read_json",
    "read_jsonl",
    "safe_name",
    "why_not_a_file",
]

#: What a name that becomes (part of) a file name may be: a letter or digit, then up
#: to 127 letters, digits and ``_ . = + -``; never ``..`` (no separators, no parent).
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.=+-]{0,127}")
LOCK_FILE = ".f1-marl.lock"


def safe_name(value: object, field: str) -> str:
    """``value`` if it is a safe file-name part (:data:`SAFE_NAME`, no ``..``), else an
    :class:`~f1_marl.errors.InvalidParameterError` naming ``field`` and the value. The
    one check of every name that becomes a file name (car, sweep case, sweep, label)."""
    if not isinstance(value, str) or not SAFE_NAME.fullmatch(value) or ".." in value:
        raise InvalidParameterError(
            f"{field} = {value!r} cannot name a file: it must start with a letter or digit "
            "and use only letters, digits and _ . = + - (at most 128 characters, no '..')"
        )
    return value


def file_part(text: str, default: str = "x") -> str:
    """``text`` made a safe file-name part (for names the user did not choose as one,
    e.g. a track file's stem ``My track``: each other character becomes ``_``)."""
    part = re.sub(r"[^A-Za-z0-9_.=+-]", "_", str(text)).replace("..", "_")[:128]
    return part if SAFE_NAME.fullmatch(part) else default


def read_json(path: str | Path, error: type[Exception] = ResultsFileError) -> Any:
    """The JSON content of the file ``path``; a torn, damaged or unreadable file raises
    ``error`` naming it (never a bare JSONDecodeError)."""
    path = Path(path)
    try:
        return json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid JSON ({exc}); the file is torn or damaged") from None
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None


def why_not_a_file(path: str | Path) -> str:
    """Why ``path`` cannot be read as a file, for a message: "does not exist", "is a
    symlink loop", "is a broken symlink (to ...)", "is a folder", "is not a regular
    file", or "cannot be reached (...)"."""
    path = Path(path)
    try:
        path.stat()
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "is a symlink loop"
        if path.is_symlink():
            return f"is a broken symlink (to {os.readlink(path)})"
        if exc.errno == errno.ENOENT:
            return "does not exist"
        return f"cannot be reached ({exc.strerror or exc})"
    if path.is_dir():
        return "is a folder"
    return "exists" if path.is_file() else "is not a regular file"


def inside(folder: str | Path, path: str | Path) -> Path:
    """``path`` (relative paths are taken in ``folder``), refused with
    :class:`~f1_marl.errors.OutputPathError` unless it resolves to a place under
    ``folder`` (symlinks followed): no file is ever written outside the folder named."""
    folder = Path(folder)
    target = Path(path) if Path(path).is_absolute() else folder / path
    root = folder.resolve()
    where = target.resolve()
    if where != root and root not in where.parents:
        raise OutputPathError(
            f"{target}: resolves to {where}, outside the output folder {folder}; refused"
        )
    return target


def _write_failed(path: Path, exc: OSError) -> OutputPathError:
    """The error of an OSError raised while ``path`` was written."""
    why = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        why = "no space left on the device"
    return OutputPathError(f"{path}: could not be written ({why}); the previous file, if "
                           "any, is kept")


def _default_mode() -> int:
    """Permission bits a plain ``open(path, "w")`` would give a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is fsynced and renamed
    to ``path`` (replacing any previous file), on any exception (KeyboardInterrupt
    included) it is removed and ``path`` is left as it was.

    The temporary name ends with ``path``'s own suffix (``.npz``, ``.png``, ...) so that
    writers that pick or append a format from the name (``np.savez``, ``savefig``)
    write exactly the yielded path. The folder must exist; a folder where the file
    should go, a missing folder or a folder without write permission raise
    :class:`~f1_marl.errors.OutputPathError` naming the path before anything is written.
    """
    path = Path(path)
    folder = path.parent
    if path.is_dir():
        raise OutputPathError(f"{path}: is a folder, a file cannot be written there")
    # the name is drawn before the file is created (inside a try) so that an interrupt
    # at any moment leaves no temporary file behind
    tmp = folder / f".{path.name}.{secrets.token_hex(6)}.tmp{path.suffix}"
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except FileNotFoundError:
        raise OutputPathError(f"{path}: cannot be written: no folder {folder}") from None
    except OSError as exc:
        raise OutputPathError(
            f"{path}: cannot be written in {folder} ({exc.strerror or exc})"
        ) from None
    except BaseException:
        with suppress(OSError):
            tmp.unlink()
        raise
    try:
        try:
            yield tmp
        except OutputPathError:
            raise
        except OSError as exc:  # the writer's: a full disk, an I/O error
            if _caused_by_interrupt(exc):
                raise
            raise _write_failed(path, exc) from None
        if not tmp.is_file():
            raise FileNotFoundError(f"{tmp}: the writer did not create the temporary file")
        try:
            mode = (path.stat().st_mode & 0o7777) if path.exists() else _default_mode()
            os.chmod(tmp, mode)
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, path)
        except OutputPathError:
            raise
        except OSError as exc:
            raise _write_failed(path, exc) from None
    except BaseException as exc:
        with suppress(OSError):
            tmp.unlink()
        if not isinstance(exc, KeyboardInterrupt) and _caused_by_interrupt(exc):
            # a writer that turned Ctrl-C into its own error (np.savez: "Can't close the
            # ZIP file ..."): it stays a request to stop, not a failed write
            raise KeyboardInterrupt from exc
        raise
    _fsync_dir(folder)


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in the cause/context chain of ``exc``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return path


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`); returns the path."""
    return atomic_write_bytes(path, text.encode(encoding))


def save_figure(fig: Any, path: str | Path, **savefig: Any) -> Path:
    """Save the matplotlib figure ``fig`` to ``path`` atomically (see
    :func:`atomic_path`), its folder made first; ``savefig`` go to ``fig.savefig``
    (dpi, format, bbox_inches). Returns the path. The one rule of every figure file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # an interrupted save keeps the previous file
        fig.savefig(tmp, **savefig)
    return path


def json_safe(value: Any, *, keep_nonfinite: bool = False) -> Any:
    """``value`` with numpy arrays/scalars turned into lists/Python numbers, tuples into
    lists, dict keys into strings and every non-finite float (NaN, +-inf) into None
    (kept as floats with ``keep_nonfinite``, for Python-only JSON such as a solution's
    metadata)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v, keep_nonfinite=keep_nonfinite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v, keep_nonfinite=keep_nonfinite) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return json_safe(value.tolist(), keep_nonfinite=keep_nonfinite)  # numpy value
    if isinstance(value, float) and not math.isfinite(value) and not keep_nonfinite:
        return None
    return value


def dumps_strict(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`json_safe` ``(value)`` that can never emit NaN/Infinity."""
    return json.dumps(json_safe(value), allow_nan=False, **kwargs)


def _last_line_start(path: Path) -> int:
    """Byte offset at which the last line of ``path`` starts (0 if it has no newline)."""
    with open(path, "rb") as fh:
        pos = fh.seek(0, os.SEEK_END)
        while pos > 0:
            step = min(4096, pos)
            pos -= step
            fh.seek(pos)
            cut = fh.read(step).rfind(b"\n")
            if cut >= 0:
                return pos + cut + 1
    return 0


def append_jsonl(path: str | Path, obj: Any) -> None:
    """Append ``obj`` as one strict-JSON line to ``path`` (created if missing).

    The line goes out in a single ``os.write`` on an ``O_APPEND`` descriptor and is
    fsynced, so a reader sees it whole or not at all. If the file ends in a torn line
    (an earlier writer was killed mid-line), that line is removed first (with a
    warning) so that the new record does not fuse with it.
    """
    path = Path(path)
    line = (dumps_strict(obj) + "\n").encode("utf-8")
    if path.is_file() and path.stat().st_size > 0:
        start = _last_line_start(path)
        with open(path, "rb") as fh:
            fh.seek(start)
            tail = fh.read()
        if tail.strip():
            try:
                json.loads(tail)
                line = b"\n" + line  # a complete last record that only lacks its newline
            except ValueError:
                warnings.warn(
                    f"{path}: removing a torn last line ({len(tail)} bytes at byte {start})",
                    stacklevel=2,
                )
                _rewrite_without_tail(path, start)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    except OSError as exc:
        raise OutputPathError(
            f"{path}: cannot append to it ({exc.strerror or exc})"
            + (": it is a folder" if path.is_dir() else "")
        ) from None
    try:
        view = memoryview(line)
        while view:
            written = os.write(fd, view)
            view = view[written:]
        os.fsync(fd)
    except OSError as exc:  # a full disk: a torn line is removed by the next append
        raise OutputPathError(
            str(_write_failed(path, exc)).replace("be written", "append a record to it")
        ) from None
    finally:
        os.close(fd)


def _rewrite_without_tail(path: Path, keep: int) -> None:
    """Atomically replace ``path`` by its first ``keep`` bytes."""
    with open(path, "rb") as fh:
        data = fh.read(keep)
    atomic_write_bytes(path, data)


def read_jsonl(path: str | Path, *, repair: bool = False) -> list[Any]:
    """The records of the JSON-lines file ``path`` (blank lines ignored; [] if missing).

    A last line that is not valid JSON is the trace of an interrupted writer: it is
    skipped with a warning naming the file and line, and with ``repair=True`` the file
    is rewritten atomically without it (only while no other process appends to it: a
    line appended between the read and the rewrite would be lost; a resuming runner is
    the only writer). An invalid line before the last raises
    :class:`~f1_marl.errors.ResultsFileError` naming the file and the line number.
    """
    path = Path(path)
    if not path.exists():
        return []
    if not path.is_file():
        raise ResultsFileError(f"{path}: is not a file (a JSON-lines results file expected)")
    data = path.read_bytes()
    lines = data.split(b"\n")
    last = max((i for i, raw in enumerate(lines) if raw.strip()), default=-1)
    records: list[Any] = []
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            records.append(json.loads(raw))
        except ValueError as exc:
            if i != last:
                raise ResultsFileError(
                    f"{path}: line {i + 1} is not valid JSON ({exc}); the file is corrupt "
                    f"before its last line, fix or remove it"
                ) from None
            action = "removed" if repair else "skipped"
            warnings.warn(
                f"{path}: line {i + 1} is a torn or invalid last line ({len(raw)} bytes), {action}",
                stacklevel=2,
            )
            if repair:
                keep = sum(len(x) + 1 for x in lines[:i])
                _rewrite_without_tail(path, keep)
    return records


def check_writable_dir(folder: str | Path) -> Path:
    """Check, before any long work, that files can be created in ``folder`` (created
    if missing, with its parents); returns it. Raises :class:`OutputPathError` naming
    the path and why: it is a file, a parent is a file, permission is denied (checked
    with ``os.access`` and by creating and removing a probe file), or it cannot be
    created."""
    folder = Path(folder)
    for parent in [folder, *folder.parents]:
        if parent.exists() and not parent.is_dir():
            if parent == folder:
                why = "exists and is a file, not a folder"
            else:
                why = f"is under {parent}, which is a file, not a folder"
            raise OutputPathError(f"output folder {folder}: {why}")
        if parent.exists():
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(
            f"output folder {folder}: cannot be created ({exc.strerror or exc})"
        ) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputPathError(f"output folder {folder}: not writable (permission denied)")
    try:
        fd, probe = tempfile.mkstemp(prefix=".f1_marl_write_probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(
            f"output folder {folder}: a file cannot be created in it ({exc.strerror or exc})"
        ) from None
    return folder


@contextmanager
def folder_lock(folder: str | Path, what: str) -> Iterator[Path]:
    """Hold ``folder``'s lock (``fcntl.flock`` on ``folder/.f1-marl.lock``) while the
    block runs: one writer (a solve, a sweep, a training run) per output folder at a
    time. A second one gets an :class:`~f1_marl.errors.OutputPathError` at once naming
    the folder and the holder (its pid and command); the lock goes with the process,
    so a killed holder leaves nothing to clean up. ``what`` says who holds it."""
    folder = Path(folder)
    lock = folder / LOCK_FILE
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise OutputPathError(f"{lock}: the folder's lock cannot be opened "
                              f"({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown"
            raise OutputPathError(
                f"output folder {folder}: in use by another f1-marl run (pid {holder}); "
                "wait for it to finish or use another --out"
            ) from None
        with suppress(OSError):
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()} ({what})\n".encode(), 0)
        yield folder
    finally:
        os.close(fd)  # releases the lock
