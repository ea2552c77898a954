"""Atomic file output: a run directory is either complete or untouched."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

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


def write_files_atomically(directory: str | os.PathLike[str], files: Mapping[str, str]) -> Path:
    """Write every ``name -> text`` into ``directory`` so that no file is ever half-written.

    All files are first written to temporary names in the same directory, then renamed into place
    (``os.replace`` is atomic on POSIX); on any error the temporaries are removed.
    """
    out = Path(directory)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    temps: dict[str, str] = {}
    try:
        for name, text in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out)
            temps[name] = tmp
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        for name, tmp in temps.items():
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give ordinary permissions
            os.replace(tmp, out / name)
    except BaseException:
        for tmp in temps.values():
            if os.path.exists(tmp):
                os.unlink(tmp)
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return out
