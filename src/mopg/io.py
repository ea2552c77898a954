"""Atomic file output: a run directory is either complete or untouched."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np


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
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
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
