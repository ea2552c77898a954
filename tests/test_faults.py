"""Fault injection: kill -9 mid-run and mid-write, corrupt and foreign cache entries, concurrent
reproductions, unwritable ``--out``. Each test checks that nothing finished is lost and that
nothing is ever half-written (a cache entry or a run directory is complete, with a manifest that
checks, or absent).

The runs are tiny sampled RA runs on ``lqg2`` (well under a second each); drivers that are
killed run in subprocesses in their own session, with timeouts, and are killed whole at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path

import pytest

from mopg.cli import main
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.tables import config_key, read_entry, run_many
from mopg.io import MANIFEST_FILE, check_manifest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux /proc")

KEYS = ("seed", "loss", "iterations", "solutions", "samples", "hypervolume")
TINY = ["episodes=20", "directions=4", "max_iter=15"]  # ~0.1 s per run
SEEDS = (0, 1, 2, 4, 5, 6, 7)  # seed 3 diverges with TINY (the unstable-gain error)
SLOW = ["episodes=600", "directions=6", "max_iter=60"]  # ~1 s per run

DRIVER = textwrap.dedent(
    """
    import json, sys
    from mopg.experiments import tables
    from mopg.experiments.configs import apply_sets, default_config

    spec = json.loads(sys.argv[1])
    configs = [apply_sets(default_config("lqg2", "ra", "sampled", seed=s), spec["sets"])
               for s in spec["seeds"]]
    if spec.get("log"):  # record every run this process computes
        compute = tables.backends._compute
        def logged(config):
            with open(spec["log"], "a") as fh:
                fh.write(tables.config_key(config) + "\\n")
            return compute(config)
        tables.backends._compute = logged
    out = tables.run_many(configs, cache_dir=spec["cache"], workers=spec["workers"])
    print(json.dumps([{k: r[k] for k in spec["keys"]} for r in out]))
    """
)


def configs(sets: list[str], seeds: Sequence[int]) -> list[dict]:
    return [apply_sets(default_config("lqg2", "ra", "sampled", seed=s), sets) for s in seeds]


def numbers(summaries: list[dict]) -> list[dict]:
    return [{k: s[k] for k in KEYS} for s in summaries]


def start_driver(
    cache: Path, sets: list[str], seeds: Sequence[int], workers: int, log: Path | None = None
) -> subprocess.Popen:
    spec = {"cache": str(cache), "sets": sets, "seeds": list(seeds), "workers": workers,
            "keys": list(KEYS), "log": str(log) if log else None}  # fmt: skip
    return subprocess.Popen(
        [sys.executable, "-c", DRIVER, json.dumps(spec)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip


def group_alive(pgid: int) -> list[int]:
    """Live (non-zombie) processes of the process group ``pgid``."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # state, ppid, pgrp, ...
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(entry.name))
    return alive


def kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=10)


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def entries(cache: Path) -> list[Path]:
    return sorted(p for p in cache.iterdir() if p.is_dir() and not p.name.startswith("."))


def temporaries(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.name.endswith(".tmp")]


def assert_complete(cache: Path) -> None:
    """Every entry of ``cache`` is complete and is the run of its key."""
    for entry in entries(cache):
        summary, why = read_entry(entry, entry.name)
        assert summary is not None, f"{entry}: {why}"


class Cached:
    """A progress object recording how many runs were found cached and which were finished."""

    def __init__(self) -> None:
        self.cached = -1
        self.finished: list[int] = []

    def start(self, total: int, cached: int) -> None:
        self.cached = cached

    def __call__(self, summary: dict) -> None:
        self.finished.append(summary["seed"])


def test_kill9_of_the_driver_kills_its_workers_and_a_rerun_resumes(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    proc = start_driver(cache, SLOW, range(4), workers=2)
    try:
        wait_for(lambda: cache.exists() and len(entries(cache)) >= 1, 120, "a first run")
        os.kill(proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        proc.wait(timeout=10)
        wait_for(lambda: not group_alive(proc.pid), 5, "the workers to die")
        assert time.monotonic() - killed < 5
    finally:
        kill_group(proc)
    done = len(entries(cache))
    assert 1 <= done < 4  # killed mid-run
    assert_complete(cache)
    # the rerun computes only the unfinished runs and gives the uninterrupted numbers
    seen = Cached()
    resumed = run_many(configs(SLOW, range(4)), cache_dir=cache, workers=1, progress=seen)
    assert seen.cached == done and len(seen.finished) == 4 - done
    reference = run_many(configs(SLOW, range(4)), cache_dir=tmp_path / "ref", workers=2)
    assert numbers(resumed) == numbers(reference)
    assert temporaries(tmp_path) == []


def _default_sigint() -> None:
    """The child reacts to SIGINT whatever the test runner inherited: a shell without job
    control starts background commands (``.ci/run &``) with SIGINT ignored, and Python then keeps
    it ignored, as ``nohup``-style background runs of mopg should."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_and_sigterm_print_one_line_and_stop_the_workers(
    tmp_path: Path, sig, status
) -> None:
    # a slow cell (≈ a minute a run), so that the signal always lands before a run can finish
    argv = ["reproduce", "table1", "--only", "RA apx. 3-obj", "--seeds", "2", "--workers", "2",
            "--out", str(tmp_path), "--quiet"]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "mopg.cli", *argv], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_default_sigint,
    )  # fmt: skip
    try:
        wait_for(lambda: len(group_alive(proc.pid)) >= 3, 60, "the workers")  # driver + 2
        time.sleep(0.5)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # what a terminal's Ctrl-C does: the whole group
        else:
            os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=30)
        wait_for(lambda: not group_alive(proc.pid), 5, "the workers to die")
    finally:
        kill_group(proc)
    assert proc.returncode == status, err
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("mopg: interrupted: 0 of 2 runs"), err
    assert "rerun" in err or "again" in err
    assert temporaries(tmp_path) == []


KILL_WRITE = textwrap.dedent(
    """
    import os, sys, time
    from mopg import io
    real = os.fsync
    def hang(fd):  # the first file of the entry is written: stop here until killed
        real(fd)
        print("writing", flush=True)
        time.sleep(600)
    io.os.fsync = hang
    io.write_directory_atomically(sys.argv[1], {"result.json": "{}", "front.csv": "J1\\n"})
    """
)


def kill_mid_write(target: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_WRITE, str(target)], stdout=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "writing\n"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        kill_group(proc)


def test_kill9_mid_write_of_a_cache_entry_leaves_it_absent_then_cleaned(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    (cfg,) = configs(TINY, range(1))
    key = config_key(cfg)
    kill_mid_write(cache / key)
    assert not (cache / key).exists()  # absent, not half-written
    assert len(temporaries(cache)) == 1  # the killed writer's temporary directory
    (summary,) = run_many([cfg], cache_dir=cache)
    assert temporaries(cache) == []  # removed: its writer is dead
    assert read_entry(cache / key, key)[0] == summary


def test_kill9_mid_write_of_out_keeps_the_previous_run(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["run", "lqg2", "ws", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    kill_mid_write(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # untouched, complete
    assert check_manifest(out) is None
    assert len(temporaries(tmp_path)) == 1
    assert main(["run", "lqg2", "ws", "--set", "divisions=10", "--out", str(out)]) == 0
    assert temporaries(tmp_path) == []
    assert check_manifest(out) is None
    assert len((out / "front.csv").read_text().splitlines()) == 1 + 11
    capsys.readouterr()


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _rewrite_with_manifest(entry: Path, name: str, text: str) -> None:
    """Replace one file of an entry and make its manifest agree (content that is wrong, not
    damaged)."""
    import hashlib

    (entry / name).write_text(text)
    manifest = json.loads((entry / MANIFEST_FILE).read_text())
    data = text.encode()
    manifest["files"][name] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    (entry / MANIFEST_FILE).write_text(json.dumps(manifest))


def test_truncated_missing_and_foreign_entries_are_recomputed_with_one_warning(
    tmp_path: Path, capsys
) -> None:
    cache = tmp_path / "cache"
    cfgs = configs(TINY, SEEDS)
    original = run_many(cfgs, cache_dir=cache)
    keys = [config_key(c) for c in cfgs]
    _truncate(cache / keys[0] / "result.json")  # a truncated result.json
    _truncate(cache / keys[1] / "front.csv")  # a truncated front.csv
    (cache / keys[2] / "front.csv").unlink()  # a missing front.csv
    _rewrite_with_manifest(cache / keys[3], "result.json", "{}")  # `{}`: not a summary
    shutil.rmtree(cache / keys[4])  # a foreign entry: another configuration's run
    shutil.copytree(cache / keys[5], cache / keys[4])
    (cache / keys[5] / MANIFEST_FILE).unlink()  # no manifest
    shutil.rmtree(cache / keys[6])
    (cache / keys[6]).write_text("junk\n")  # a file where the entry goes
    capsys.readouterr()
    again = run_many(cfgs, cache_dir=cache)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 7, err
    assert all(line.startswith("mopg: warning: cache entry ") for line in err)
    for k in keys:  # one line names each entry
        assert sum(f"{cache / k} " in line for line in err) == 1, (k, err)
    assert "another configuration" in " ".join(err)
    assert numbers(again) == numbers(original)
    assert_complete(cache)
    capsys.readouterr()
    run_many(cfgs, cache_dir=cache)  # now all complete: no warning, nothing recomputed
    assert capsys.readouterr().err == ""


def test_concurrent_reproductions_compute_each_run_once(tmp_path: Path) -> None:
    cache, log = tmp_path / "cache", tmp_path / "computed.log"
    procs = [start_driver(cache, [*TINY, "max_iter=40"], SEEDS, 1, log) for _ in range(2)]
    outs = []
    try:
        for proc in procs:
            out, err = proc.communicate(timeout=120)
            assert proc.returncode == 0, err
            outs.append(json.loads(out))
    finally:
        for proc in procs:
            kill_group(proc)
    computed = log.read_text().split()
    assert sorted(computed) == sorted(
        {config_key(c) for c in configs([*TINY, "max_iter=40"], SEEDS)}
    )
    assert outs[0] == outs[1]
    assert_complete(cache)


def one_line_error(capsys, *argv: str) -> str:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert rc == 2 and out == "", (rc, out, err)
    assert err.startswith("mopg: error: ") and err.count("\n") == 1, err
    return err


def test_out_that_is_a_file_read_only_or_impossible(tmp_path: Path, capsys) -> None:
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    assert "not a directory" in one_line_error(capsys, "run", "lqg2", "ws", "--out", str(afile))
    assert "not a directory" in one_line_error(capsys, "run", "lqg2", "ws", "--out", f"{afile}/d")
    assert "cannot write" in one_line_error(capsys, "run", "lqg2", "ws", "--out", "/proc/mopg/d")
    if os.geteuid() == 0:  # root writes through permission bits: a read-only mount instead
        readonly = Path("/sys/mopg-test")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        readonly = ro / "d"
    assert "cannot write" in one_line_error(capsys, "run", "lqg2", "ws", "--out", str(readonly))
    # the table's output is checked before anything is computed
    t0 = time.perf_counter()
    err = one_line_error(capsys, "reproduce", "table1", "--only", "RA apx", "--out", str(afile))
    assert "not a directory" in err and time.perf_counter() - t0 < 5
    assert afile.read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] + (
        ["ro"] if os.geteuid() else []
    )
    assert temporaries(tmp_path) == []
