"""The run cache (:func:`mopg.experiments.tables.run_many`): the key of a configuration
(:func:`config_key`), the check of a cache entry (:func:`read_entry`, which measures a run
against the current reference front), and the lock per entry (:class:`_EntryLock`)."""

from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from mopg.experiments.configs import build_domain
from mopg.experiments.rundirs import load_run
from mopg.experiments.runner import reference_changed, rescore
from mopg.io import check_manifest

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no entry locks
    fcntl = None  # type: ignore[assignment]


#: Options added after runs were cached, per block of a configuration, with the value that
#: reproduces those runs: a configuration that holds one at that value hashes as it did before
#: the option existed, so adding an option does not make every cached run of its algorithm
#: stale (the key hashes the whole configuration, defaults included)
LATE_DEFAULTS: dict[str, dict[str, Any]] = {"algorithm": {"vertex_weights": None}}


def config_key(config: dict[str, Any]) -> str:
    """A stable hash of a full configuration (the cache key of its run); options of
    :data:`LATE_DEFAULTS` at their value there are left out."""
    trimmed = dict(config)
    for block, late in LATE_DEFAULTS.items():
        part = trimmed.get(block)
        if isinstance(part, dict):
            trimmed[block] = {k: v for k, v in part.items() if not (k in late and v == late[k])}
    text = json.dumps(trimmed, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: Files every cache entry holds (besides its manifest; PMGA runs add manifold.json).
ENTRY_FILES = ("result.json", "front.csv")
_SUMMARY_KEYS = (
    "seed",
    "loss",
    "iterations",
    "solutions",
    "samples",
    "hypervolume",
    "wall_seconds",
)


def read_entry(
    run_dir: str | os.PathLike[str], key: str, *, code: str | None = None
) -> tuple[dict[str, Any] | None, str | None]:
    """The summary of the complete cache entry ``run_dir`` of configuration ``key``.

    ``(summary, None)`` when its manifest checks (every file with its size and SHA-256), its
    ``result.json`` is a summary and its configuration hashes to ``key``; ``(None, None)`` when
    there is no entry; ``(None, why)`` when the entry is incomplete, corrupt or foreign. A run
    measured against an earlier reference front is measured again against the current one
    (:func:`_rescored`), or is stale if its algorithm used the reference itself. With ``code``
    (a :func:`mopg.io.code_digest`), an entry another version of the code made is stale too.
    """
    d = Path(run_dir)
    if not (d.exists() or d.is_symlink()):
        return None, None
    if not d.is_dir():
        return None, "it is not a directory"
    why = check_manifest(d, required=ENTRY_FILES)
    if why:
        return None, why
    try:
        summary = json.loads((d / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return None, f"its result.json cannot be read ({' '.join(str(exc).split())})"
    if not isinstance(summary, dict) or any(k not in summary for k in (*_SUMMARY_KEYS, "config")):
        return None, "its result.json is not a run summary"
    if not isinstance(summary["config"], dict) or config_key(summary["config"]) != key:
        return None, "it holds the run of another configuration"
    if code is not None and summary.get("code_digest") != code:
        return None, "another version of mopg's code made it (--fresh)"
    if summary.get("loss") is None:  # measured against no reference (e.g. a gym domain)
        return summary, None
    try:
        current = _rescored(summary, d)
    except (ValueError, OSError, ImportError) as exc:
        return None, f"it cannot be measured against the current reference ({exc})"
    if current is None:
        return None, "its algorithm used an earlier reference front"
    return current, None


def _rescored(summary: dict[str, Any], run_dir: Path) -> dict[str, Any] | None:
    """A cached run's summary measured against the current reference front
    (:func:`mopg.experiments.runner.rescore`; in memory, the entry is left as it was written),
    or ``None`` when the run is stale: its algorithm used an earlier reference itself
    (:data:`REFERENCE_ALGORITHMS`). One domain per configuration, so each reference is loaded
    once per reproduction."""

    domain = _reference_domain(json.dumps(summary["config"]["domain"], sort_keys=True))
    if not reference_changed(summary, domain):
        return summary
    if summary.get("algorithm") in REFERENCE_ALGORITHMS:
        return None
    return rescore(summary, load_run(run_dir).J, domain)


#: algorithms whose output depends on the reference front (the policy-class limit optimises
#: each SDP weight on the reference's objective ranges): rerun, not rescored, when it changes
REFERENCE_ALGORITHMS = frozenset({"limit"})


@functools.lru_cache(maxsize=64)
def _reference_domain(domain_config: str) -> Any:

    return build_domain({"domain": json.loads(domain_config)})


class _EntryLock:
    """An exclusive ``fcntl`` lock on one cache entry (``CACHE/.KEY.lock``), so concurrent
    reproductions sharing a cache compute each run once; the kernel drops it when its holder
    dies. Without ``fcntl`` (Windows) it always succeeds."""

    def __init__(self, cache: Path, key: str) -> None:
        self.path = cache / f".{key}.lock"
        self.fd: int | None = None

    def acquire(self) -> bool:
        if fcntl is None:
            return True
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self.fd = fd
        return True

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the lock
            self.fd = None
