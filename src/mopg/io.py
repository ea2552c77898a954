"""Atomic file output: a file or a run directory is either complete or untouched.

Files are written to a temporary sibling and renamed into place; a run directory
(:func:`write_directory_atomically`) is written whole to a temporary sibling directory with a
manifest of its files' sizes and SHA-256 digests (:data:`MANIFEST_FILE`, checked by
:func:`check_manifest`) and then renamed onto its final name, so no directory ever mixes the files
of two runs. Temporaries are named ``.NAME.HOST-PID.RANDOM.tmp``; those left by a killed process
of this host are removed by the next write of the same name (:func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import ctypes
import errno
import functools
import glob
import hashlib
import json
import os
import re
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np


@functools.cache
def code_digest() -> str:
    """A hash of the installed mopg package's source (every ``.py`` and ``.toml`` file, paths
    and bytes): the code a run was made by, recorded in its summary, so that ``mopg reproduce
    --fresh`` can tell the cache entries another version of the code made."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.suffix in (".py", ".toml") and "__pycache__" not in path.parts and path.is_file():
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()[:16]


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not np.isfinite(x):
        return None  # strict JSON has no NaN / Infinity
    return x


def to_json(obj: Any) -> str:
    """JSON text of ``obj`` with numpy arrays and scalars converted."""
    return json.dumps(_jsonable(obj), indent=2, allow_nan=False)


def front_csv(J: np.ndarray, theta: np.ndarray) -> str:
    """CSV text: header ``J1..Jq,theta1..thetad`` then one row per solution (``%.17g``)."""
    q, d = J.shape[1], theta.shape[1]
    header = ",".join([f"J{i + 1}" for i in range(q)] + [f"theta{j + 1}" for j in range(d)])
    rows = np.hstack([J, theta])
    lines = [header] + [",".join(f"{v:.17g}" for v in row) for row in rows]
    return "\n".join(lines) + "\n"


#: What :func:`write_bytes_atomically` writes: the bytes, or a function writing them to a file.
Payload = bytes | Callable[[BinaryIO], object]


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _remove(path: str) -> None:
    if os.path.exists(path):
        os.unlink(path)


def _write_temporary(directory: Path, name: str, data: Payload) -> str:
    """A new, complete temporary file beside ``directory / name`` holding ``data``; its path.

    The file is flushed and fsynced and gets ordinary permissions (``0o666`` minus the umask;
    ``mkstemp`` creates ``0o600``); on any error it is removed.
    """
    remove_stale_temporaries(directory, name)
    fd, tmp = tempfile.mkstemp(prefix=_temporary_prefix(name), suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            if isinstance(data, bytes):
                fh.write(data)
            else:
                data(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
    except BaseException:
        _remove(tmp)
        raise
    return tmp


def write_bytes_atomically(path: str | os.PathLike[str], data: Payload) -> Path:
    """Write ``data`` (bytes, or ``data(fh)`` on a binary file) to ``path``, never half-written.

    The bytes go to a temporary file in the same directory (created, with its parents, if
    absent), which is then renamed onto ``path`` (``os.replace`` is atomic on POSIX); on any error
    the temporary file is removed and ``path`` is untouched. The one atomic-write primitive of the
    package: :func:`write_files_atomically` writes several files the same way.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = _write_temporary(out.parent, out.name, data)
    try:
        os.replace(tmp, out)
    except BaseException:
        _remove(tmp)
        raise
    return out


def write_files_atomically(directory: str | os.PathLike[str], files: Mapping[str, str]) -> Path:
    """Write every ``name -> text`` (UTF-8) into ``directory`` so that no file is half-written.

    All files are first written to temporary files as :func:`write_bytes_atomically` does, and
    only then renamed into place, so a failure leaves no new file; on any error the temporaries
    are removed (and ``directory`` too if this call created it and it is still empty).
    """
    out = Path(directory)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    temps: dict[str, str] = {}
    try:
        for name, text in files.items():
            temps[name] = _write_temporary(out, name, text.encode("utf-8"))
        for name, tmp in temps.items():
            os.replace(tmp, out / name)
    except BaseException:
        for tmp in temps.values():
            _remove(tmp)
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return out


# ------------------------------------------------------------------------- run directories
#: The manifest of a run directory: ``{"files": {NAME: {"bytes": N, "sha256": HEX}}}``.
MANIFEST_FILE = "MANIFEST.json"

#: This host in temporary names (dots and other separators replaced).
_HOST = re.sub(r"[^A-Za-z0-9]", "_", socket.gethostname()) or "host"
_TMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<host>[A-Za-z0-9_]+)-(?P<pid>\d+)\.[^.]+\.tmp$")
#: Temporaries without a host and pid in their name (older mopg) are stale after this long.
_LEGACY_TMP_SECONDS = 3600.0


class OutputError(ValueError):
    """An output location that cannot be written; the message names the path and the reason."""


def _temporary_prefix(name: str) -> str:
    return f".{name}.{_HOST}-{os.getpid()}."


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _is_stale(path: Path) -> bool:
    m = _TMP_RE.match(path.name)
    if m:
        return m["host"] == _HOST and not _pid_alive(int(m["pid"]))
    try:
        return time.time() - path.lstat().st_mtime > _LEGACY_TMP_SECONDS
    except OSError:
        return False


def _remove_tree(path: str | os.PathLike[str]) -> None:
    p = Path(path)
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        try:
            p.unlink()
        except FileNotFoundError:
            pass


def remove_stale_temporaries(
    directory: str | os.PathLike[str], name: str | None = None
) -> list[Path]:
    """Remove the temporaries (files or directories) in ``directory`` that killed writers left.

    A temporary ``.NAME.HOST-PID.RANDOM.tmp`` is stale when HOST is this host and process PID is
    gone (one without HOST-PID, written by an older mopg, when it is over an hour old); only those
    of ``name`` when it is given. Returns the paths removed.
    """
    d = Path(directory)
    pattern = "*.tmp" if name is None else glob.escape(f".{name}.") + "*.tmp"
    try:
        candidates = [p for p in d.glob(pattern) if p.name.startswith(".")]
    except OSError:
        return []
    removed = []
    for path in candidates:
        m = _TMP_RE.match(path.name)
        if name is not None and m is not None and m["name"] != name:
            continue  # the temporary of a longer name that starts like this one
        if _is_stale(path):
            _remove_tree(path)
            removed.append(path)
    return removed


def _digest(data: bytes) -> dict[str, Any]:
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def check_manifest(directory: str | os.PathLike[str], required: Iterable[str] = ()) -> str | None:
    """``None`` when every file listed in the manifest of ``directory`` (and every ``required``
    name is listed) has the recorded size and SHA-256; otherwise the first problem, as a phrase."""
    d = Path(directory)
    try:
        record = json.loads((d / MANIFEST_FILE).read_bytes())
    except FileNotFoundError:
        return f"it has no {MANIFEST_FILE}"
    except OSError as exc:
        return f"cannot read {MANIFEST_FILE} ({exc.strerror})"
    except ValueError:
        return f"its {MANIFEST_FILE} is not valid JSON"
    files = record.get("files") if isinstance(record, dict) else None
    if not isinstance(files, dict) or not all(isinstance(v, dict) for v in files.values()):
        return f"its {MANIFEST_FILE} is malformed"
    for name in required:
        if name not in files:
            return f"its {MANIFEST_FILE} does not list {name}"
    for name, want in files.items():
        try:
            data = (d / name).read_bytes()
        except FileNotFoundError:
            return f"{name} is missing"
        except OSError as exc:
            return f"cannot read {name} ({exc.strerror})"
        if len(data) != want.get("bytes"):
            return f"{name} has {len(data)} bytes, its manifest says {want.get('bytes')}"
        if hashlib.sha256(data).hexdigest() != want.get("sha256"):
            return f"{name} does not match the SHA-256 in its manifest"
    return None


def _output_error(path: str | os.PathLike[str], exc: OSError) -> OutputError:
    reason = exc.strerror or str(exc)
    where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(path) else ""
    return OutputError(f"cannot write {path}: {reason}{where}")


def check_output_directory(
    directory: str | os.PathLike[str],
    replaceable: Callable[[Path], str | None] | None = None,
    *,
    whole: bool = True,
) -> None:
    """Refuse, before any work is done, an output directory that cannot be written.

    Refused (:class:`OutputError`, one line): an empty path, a path that exists and is not a
    directory, an existing directory that ``replaceable(path)`` says may not be replaced (it
    returns why), the working directory or one of its parents when the directory is to be
    replaced ``whole``, and a location where nothing can be created (read-only, not a directory,
    ``/proc``). Leaves nothing behind: the check creates and removes one empty probe directory,
    in the directory itself when it exists and is kept (``whole=False``), else in its nearest
    existing ancestor.
    """
    if not str(directory).strip():
        raise OutputError("the output directory must not be empty")
    out = Path(os.path.abspath(directory))
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise OutputError(f"{directory} exists and is not a directory")
        why = replaceable(out) if replaceable is not None else None
        if why:
            raise OutputError(f"{directory} {why}")
    cwd = Path.cwd()
    if whole and (out == cwd or out in cwd.parents):
        raise OutputError(f"{directory} is the working directory or holds it; name a new directory")
    ancestor = out if not whole and out.is_dir() else out.parent
    while not (ancestor.exists() or ancestor.is_symlink()) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"cannot write {directory}: {ancestor} is not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".mopg-probe.", dir=ancestor))
    except OSError as exc:
        raise OutputError(
            f"cannot write {directory}: nothing can be created in {ancestor} ({exc.strerror})"
        ) from None


def _fsync_directory(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); ``False`` where
    the system or the file system does not support it."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _rename_into_place(tmp: Path, out: Path) -> None:
    """Move the complete directory ``tmp`` onto ``out``; an existing ``out`` is replaced whole
    (swapped atomically where supported, else moved aside first) and then removed."""
    try:
        os.rename(tmp, out)  # out absent, or an empty directory
        return
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    if _exchange(tmp, out):
        _remove_tree(tmp)  # now the previous contents of out
        return
    old = Path(tempfile.mkdtemp(prefix=_temporary_prefix(out.name), suffix=".tmp", dir=out.parent))
    os.rename(out, old)
    os.rename(tmp, out)
    _remove_tree(old)


def write_directory_atomically(
    directory: str | os.PathLike[str],
    files: Mapping[str, str | bytes],
    *,
    replaceable: Callable[[Path], str | None] | None = None,
) -> Path:
    """Write ``name -> text`` (UTF-8) or bytes as the whole of ``directory``, plus
    :data:`MANIFEST_FILE`, so that the directory is complete or absent and never mixes two writes.

    The files go to a temporary sibling directory (fsynced), which is then renamed onto
    ``directory``; a previous ``directory`` is replaced as a whole. ``replaceable`` is checked
    first, as by :func:`check_output_directory`. On any error the temporary directory is removed,
    the previous ``directory`` is untouched and an :class:`OutputError` names the path.
    """
    check_output_directory(directory, replaceable)
    out = Path(os.path.abspath(directory))
    data = {n: t.encode("utf-8") if isinstance(t, str) else bytes(t) for n, t in files.items()}
    manifest = {"files": {n: _digest(b) for n, b in data.items()}}
    data[MANIFEST_FILE] = (json.dumps(manifest, indent=2) + "\n").encode("utf-8")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(out.parent, out.name)
        tmp = Path(
            tempfile.mkdtemp(prefix=_temporary_prefix(out.name), suffix=".tmp", dir=out.parent)
        )
    except OSError as exc:
        raise _output_error(directory, exc) from None
    try:
        for name, payload in data.items():  # the manifest last
            with open(tmp / name, "xb") as fh:
                fh.write(payload)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp / name, 0o666 & ~_umask())
        os.chmod(tmp, 0o777 & ~_umask())
        _fsync_directory(tmp)
        _rename_into_place(tmp, out)
        _fsync_directory(out.parent)
    except OSError as exc:
        _remove_tree(tmp)
        raise _output_error(directory, exc) from None
    except BaseException:
        _remove_tree(tmp)
        raise
    return Path(directory)
