"""Run directories as written by ``mopg run`` and the table cache: reading one back."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RunFront:
    """A run directory written by ``mopg run``: its summary and its front."""

    path: Path
    summary: dict[str, Any]
    J: np.ndarray
    theta: np.ndarray
    continuous: bool

    @property
    def q(self) -> int:
        return int(self.J.shape[1])

    @property
    def config(self) -> dict[str, Any]:
        return self.summary["config"]

    @property
    def domain(self) -> str:
        return str(self.summary["domain"])

    @property
    def algorithm(self) -> str:
        return str(self.summary["algorithm"])

    def label(self, with_domain: bool = False) -> str:
        """Legend text: algorithm, setting, seed (and the domain), loss when known."""
        s = self.summary
        text = f"{self.algorithm.upper()} ({s.get('setting')}, seed {s.get('seed')})"
        if with_domain:
            text = f"{self.domain} {text}"
        if s.get("loss") is not None:
            text += f", loss {s['loss']:.3g}"
        return text


def load_run(run_dir: str | Path) -> RunFront:
    """Read ``result.json`` and ``front.csv`` of a run directory; a one-line ValueError when it
    is missing, is not a run directory or is malformed."""
    path = Path(run_dir)
    if not path.exists():
        raise ValueError(f"no such run directory: {str(path)!r}")
    if not path.is_dir():
        raise ValueError(f"{str(path)!r} is not a directory; expected one written by 'mopg run'")
    summary_file, front_file = path / "result.json", path / "front.csv"
    if not summary_file.is_file():
        raise ValueError(
            f"{str(path)!r} is not a run directory: it has no result.json (write one with "
            "'mopg run DOMAIN ALGORITHM --out DIR')"
        )
    try:
        summary = json.loads(summary_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {str(summary_file)!r}: {exc}") from None
    if not isinstance(summary, dict) or not {"domain", "algorithm", "config"} <= set(summary):
        raise ValueError(f"{str(summary_file)!r} is not a result.json written by 'mopg run'")
    try:
        lines = front_file.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {str(front_file)!r}: {exc}") from None
    header = lines[0].split(",") if lines else []
    q = sum(1 for h in header if re.fullmatch(r"J\d+", h))
    if q == 0 or header[:q] != [f"J{i + 1}" for i in range(q)]:
        raise ValueError(f"{str(front_file)!r} has no J1..Jq header; not written by 'mopg run'")
    try:
        rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:] if ln.strip()])
    except ValueError:
        raise ValueError(f"{str(front_file)!r} holds a value that is not a number") from None
    rows = rows.reshape(-1, len(header))
    continuous = (path / "manifold.json").is_file()
    return RunFront(path, summary, rows[:, :q], rows[:, q:], continuous)
