"""``mopg.io``: JSON and CSV text, atomic files and run directories with a manifest.

(Killing a writer mid-write, and ``mopg run --out`` on impossible locations, are tested in
``tests/test_faults.py``; here the functions themselves, in this process.)
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import re
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mopg import io
from mopg.io import (
    MANIFEST_FILE,
    OutputError,
    check_manifest,
    check_output_directory,
    front_csv,
    remove_stale_temporaries,
    to_json,
    write_bytes_atomically,
    write_directory_atomically,
    write_files_atomically,
)

#: this host as it appears in temporary names (``.NAME.HOST-PID.RANDOM.tmp``)
HOST = re.sub(r"[^A-Za-z0-9]", "_", socket.gethostname()) or "host"
#: above Linux's largest possible pid (``PID_MAX_LIMIT = 2**22``): never a live process
DEAD_PID = 2**22 + 1


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def listing(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


# ----------------------------------------------------------------------------- JSON and CSV
json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**63)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=20,
)


@given(json_values)
@settings(max_examples=60, derandomize=True, deadline=None)
def test_to_json_round_trips_finite_values_exactly(value) -> None:
    assert json.loads(to_json(value)) == value


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=6))
@settings(max_examples=40, derandomize=True, deadline=None)
def test_to_json_round_trips_numpy_arrays_bit_for_bit(values) -> None:
    a = np.array(values).reshape(len(values), 1)
    back = np.array(json.loads(to_json({"a": a}))["a"])
    np.testing.assert_array_equal(back, a)
    assert back.dtype == np.float64


def test_to_json_converts_numpy_scalars_tuples_and_keys() -> None:
    text = to_json(
        {1: np.int64(3), "f": np.float32(0.5), "b": np.bool_(True), "t": (1, np.uint8(2)),
         "m": np.arange(4).reshape(2, 2), "z": np.array(2.5)}
    )  # fmt: skip
    assert json.loads(text) == {"1": 3, "f": 0.5, "b": True, "t": [1, 2], "m": [[0, 1], [2, 3]],
                                "z": 2.5}  # fmt: skip
    assert text.startswith("{\n  ")  # indented


def test_to_json_writes_non_finite_numbers_as_null_strict_json() -> None:
    """Strict JSON has no NaN or Infinity: every non-finite float, Python or numpy, scalar or in
    an array, becomes ``null``."""
    value = {"nan": math.nan, "inf": np.float64(np.inf), "neg": np.float32(-np.inf),
             "arr": np.array([1.0, np.nan, -np.inf]), "zero_d": np.array(np.nan),
             "nested": [{"x": (math.inf,)}]}  # fmt: skip
    text = to_json(value)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"nan": None, "inf": None, "neg": None, "arr": [1.0, None, None],
                                "zero_d": None, "nested": [{"x": [None]}]}  # fmt: skip


def test_to_json_refuses_what_json_cannot_hold() -> None:
    with pytest.raises(TypeError):
        to_json({"s": {1, 2}})


def test_front_csv_layout_and_exact_numbers() -> None:
    rng = np.random.default_rng(3)
    J = np.vstack([[1.0 / 3.0, -0.0], [1e-300, -1.7976931348623157e308], rng.standard_normal(2)])
    theta = np.vstack([[math.pi, 2.0, -1e-17], rng.standard_normal((2, 3))])
    text = front_csv(J, theta)
    lines = text.split("\n")
    assert lines[0] == "J1,J2,theta1,theta2,theta3"
    assert len(lines) == 1 + 3 + 1 and lines[-1] == ""  # one line per solution, final newline
    assert all(line.count(",") == 4 for line in lines[:-1])
    back = np.array([[float(v) for v in line.split(",")] for line in lines[1:-1]])
    np.testing.assert_array_equal(back, np.hstack([J, theta]))  # %.17g: every double exactly
    assert front_csv(np.zeros((0, 2)), np.zeros((0, 1))) == "J1,J2,theta1\n"


def test_front_csv_needs_as_many_parameter_rows_as_returns() -> None:
    with pytest.raises(ValueError):
        front_csv(np.zeros((2, 2)), np.zeros((3, 1)))


# ----------------------------------------------------------------------------- atomic files
def test_write_bytes_atomically_writes_bytes_or_a_writer_and_creates_parents(
    tmp_path: Path, umask_022
) -> None:
    target = tmp_path / "a" / "b" / "out.bin"
    assert write_bytes_atomically(target, b"one") == target
    assert target.read_bytes() == b"one"
    assert target.stat().st_mode & 0o777 == 0o644  # ordinary permissions, not mkstemp's 0o600
    write_bytes_atomically(target, lambda fh: fh.write(b"two"))
    assert target.read_bytes() == b"two"
    assert listing(target.parent) == {"out.bin": b"two"}  # no temporary left


def test_write_bytes_atomically_failure_leaves_the_old_file_and_no_temporary(
    tmp_path: Path,
) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"previous")

    def half(fh) -> None:
        fh.write(b"half of the new cont")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        write_bytes_atomically(target, half)
    assert listing(tmp_path) == {"out.bin": b"previous"}


def test_write_files_atomically_writes_all_or_nothing(tmp_path: Path) -> None:
    out = tmp_path / "new"
    write_files_atomically(out, {"a.txt": "α\n", "b.txt": "b\n"})
    assert listing(out) == {"a.txt": "α\n".encode(), "b.txt": b"b\n"}
    with pytest.raises(AttributeError):  # the second value is not text: after a temporary
        write_files_atomically(out, {"a.txt": "changed\n", "b.txt": b"bytes"})  # type: ignore[dict-item]
    assert listing(out) == {"a.txt": "α\n".encode(), "b.txt": b"b\n"}  # neither file replaced
    fresh = tmp_path / "fresh"
    with pytest.raises(AttributeError):
        write_files_atomically(fresh, {"a.txt": "x", "b.txt": None})  # type: ignore[dict-item]
    assert not fresh.exists()  # the directory this call created is removed again


# ---------------------------------------------------------------------------- run directories
FILES = {"result.json": '{"loss": 0.5}\n', "front.csv": "J1,J2\n1,2\n", "raw.bin": b"\x00\xff"}


def test_write_directory_atomically_writes_the_files_and_their_manifest(
    tmp_path: Path, umask_022
) -> None:
    out = tmp_path / "run"
    assert write_directory_atomically(out, FILES) == out
    data = {n: t.encode() if isinstance(t, str) else t for n, t in FILES.items()}
    manifest = json.loads((out / MANIFEST_FILE).read_text())
    assert manifest == {
        "files": {n: {"bytes": len(b), "sha256": hashlib.sha256(b).hexdigest()}
                  for n, b in data.items()}
    }  # fmt: skip
    assert {k: v for k, v in listing(out).items() if k != MANIFEST_FILE} == data
    assert check_manifest(out, required=["result.json", "front.csv"]) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary left
    assert out.stat().st_mode & 0o777 == 0o755
    assert {(out / n).stat().st_mode & 0o777 for n in data} == {0o644}


@pytest.mark.parametrize("exchange", [True, False])
def test_a_previous_directory_is_replaced_as_a_whole(
    tmp_path: Path, monkeypatch, exchange: bool
) -> None:
    """No file of the previous run survives, whether the swap is atomic (``renameat2``) or, where
    the system cannot swap, the previous directory is moved aside first."""
    if not exchange:
        monkeypatch.setattr(io, "_exchange", lambda a, b: False)
    out = tmp_path / "run"
    write_directory_atomically(out, {**FILES, "old.txt": "from the first run\n"})
    write_directory_atomically(out, {"result.json": "{}\n"})
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_FILE, "result.json"]
    assert (out / "result.json").read_text() == "{}\n"
    assert check_manifest(out) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    empty = tmp_path / "empty"
    empty.mkdir()
    write_directory_atomically(empty, {"a": "1"})
    assert check_manifest(empty, required=["a"]) is None


def test_replaceable_can_refuse_an_existing_directory(tmp_path: Path) -> None:
    out = tmp_path / "run"
    asked: list[Path] = []

    def only_runs(path: Path) -> str | None:
        asked.append(path)
        return None if (path / MANIFEST_FILE).exists() else "is not a run directory"

    write_directory_atomically(out, FILES, replaceable=only_runs)
    assert asked == []  # nothing to replace yet
    write_directory_atomically(out, {"result.json": "{}"}, replaceable=only_runs)
    assert asked == [out]
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work\n")
    with pytest.raises(OutputError, match=r"precious is not a run directory$"):
        write_directory_atomically(precious, FILES, replaceable=only_runs)
    assert listing(precious) == {"thesis.tex": b"years of work\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious", "run"]


def test_a_file_where_the_directory_goes_is_refused_and_kept(tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    with pytest.raises(OutputError, match="exists and is not a directory"):
        write_directory_atomically(afile, FILES)
    with pytest.raises(OutputError, match="is not a directory"):
        write_directory_atomically(afile / "sub", FILES)
    assert listing(tmp_path) == {"afile": b"keep me\n"}


def test_the_working_directory_and_its_parents_are_refused(tmp_path: Path, monkeypatch) -> None:
    cwd = tmp_path / "here"
    cwd.mkdir()
    (cwd / "notes").write_text("mine\n")
    monkeypatch.chdir(cwd)
    for target in (".", str(cwd), str(tmp_path)):
        with pytest.raises(OutputError, match="working directory"):
            write_directory_atomically(target, FILES)
    assert listing(cwd) == {"notes": b"mine\n"}
    write_directory_atomically("sub", FILES)  # a new directory inside it is fine
    assert check_manifest(cwd / "sub") is None


@pytest.mark.parametrize("previous", [True, False])
def test_a_failure_mid_write_leaves_the_previous_directory_or_nothing(
    tmp_path: Path, previous: bool
) -> None:
    """The second file cannot be created (its name holds a missing subdirectory) after the first
    was written: an :class:`OutputError` names the path, the temporary directory is gone and the
    previous run is untouched (or, without one, nothing exists)."""
    out = tmp_path / "run"
    if previous:
        write_directory_atomically(out, FILES)
    before = listing(out) if previous else None
    with pytest.raises(OutputError, match=rf"^cannot write {re.escape(str(out))}: "):
        write_directory_atomically(out, {"first.txt": "written\n", "no/such.txt": "fails\n"})
    assert sorted(p.name for p in tmp_path.iterdir()) == (["run"] if previous else [])
    if previous:
        assert listing(out) == before
        assert check_manifest(out) is None


def test_a_failure_of_the_final_rename_keeps_the_previous_run(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "run"
    write_directory_atomically(out, FILES)
    before = listing(out)
    real_rename = os.rename

    def failing(src, dst, *args, **kwargs):
        if Path(dst) == out:
            raise OSError(errno.EIO, "Input/output error", str(dst))
        return real_rename(src, dst, *args, **kwargs)

    monkeypatch.setattr(io.os, "rename", failing)
    with pytest.raises(OutputError, match="Input/output error"):
        write_directory_atomically(out, {"result.json": "{}"})
    monkeypatch.undo()
    assert listing(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.xfail(
    strict=True,
    reason="io._rename_into_place without renameat2: when the rename of the new directory fails "
    "after the previous one was moved aside, the previous run is left under a temporary name "
    "(removed by a later write once this process is gone) and the directory is absent",
)
def test_a_failure_between_the_two_renames_of_the_fallback_keeps_the_previous_run(
    tmp_path: Path, monkeypatch
) -> None:
    out = tmp_path / "run"
    write_directory_atomically(out, FILES)
    before = listing(out)
    real_rename = os.rename

    def failing(src, dst, *args, **kwargs):
        if Path(dst) == out and not out.exists():  # the previous run has just been moved aside
            raise OSError(errno.EIO, "Input/output error", str(dst))
        return real_rename(src, dst, *args, **kwargs)

    monkeypatch.setattr(io, "_exchange", lambda a, b: False)  # a system that cannot swap
    monkeypatch.setattr(io.os, "rename", failing)
    with pytest.raises(OutputError, match="Input/output error"):
        write_directory_atomically(out, {"result.json": "{}"})
    monkeypatch.undo()
    assert out.is_dir() and listing(out) == before


def test_an_interrupt_mid_write_removes_the_temporary_and_propagates(
    tmp_path: Path, monkeypatch
) -> None:
    out = tmp_path / "run"
    write_directory_atomically(out, FILES)
    before = listing(out)
    real_fsync, calls = os.fsync, []

    def interrupted(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real_fsync(fd)

    monkeypatch.setattr(io.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_directory_atomically(out, {"a": "1", "b": "2"})
    monkeypatch.undo()
    assert listing(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_temporaries_of_dead_writers_of_the_same_name_are_removed(tmp_path: Path) -> None:
    stale_dir = tmp_path / f".run.{HOST}-{DEAD_PID}.abc123.tmp"
    stale_dir.mkdir()
    (stale_dir / "result.json").write_text("{")
    live = tmp_path / f".run.{HOST}-{os.getpid()}.def456.tmp"  # a writer still running
    live.mkdir()
    other_name = tmp_path / f".run.x.{HOST}-{DEAD_PID}.ghi789.tmp"  # the temporary of "run.x"
    other_name.mkdir()
    other_host = tmp_path / f".run.elsewhere-{DEAD_PID}.jkl012.tmp"  # its pid means nothing here
    other_host.mkdir()
    legacy_old = tmp_path / ".run.abcdef.tmp"  # an older mopg's name: stale after an hour
    legacy_old.write_text("")
    two_hours_ago = time.time() - 7200
    os.utime(legacy_old, (two_hours_ago, two_hours_ago))
    legacy_new = tmp_path / ".run.ghijkl.tmp"
    legacy_new.write_text("")
    write_directory_atomically(tmp_path / "run", FILES)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["run", live.name, other_name.name, other_host.name, legacy_new.name])
    removed = remove_stale_temporaries(tmp_path)  # every name
    assert removed == [other_name]


# ------------------------------------------------------------------------------- manifests
@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    write_directory_atomically(out, FILES)
    return out


def test_check_manifest_detects_truncated_edited_and_missing_files(run_dir: Path) -> None:
    size = len(FILES["front.csv"])
    (run_dir / "front.csv").write_text(FILES["front.csv"][:-3])
    assert check_manifest(run_dir) == f"front.csv has {size - 3} bytes, its manifest says {size}"
    (run_dir / "front.csv").write_text(FILES["front.csv"].replace("1,2", "1,3"))  # same size
    assert check_manifest(run_dir) == "front.csv does not match the SHA-256 in its manifest"
    (run_dir / "front.csv").unlink()
    assert check_manifest(run_dir) == "front.csv is missing"


def test_check_manifest_reports_a_missing_invalid_or_incomplete_manifest(run_dir: Path) -> None:
    manifest = run_dir / MANIFEST_FILE
    good = manifest.read_text()
    assert check_manifest(run_dir, required=["summary.json"]) == (
        f"its {MANIFEST_FILE} does not list summary.json"
    )
    (run_dir / "extra.txt").write_text("not listed\n")
    assert check_manifest(run_dir) is None  # only the listed files are checked
    manifest.write_text(good[:-10])
    assert check_manifest(run_dir) == f"its {MANIFEST_FILE} is not valid JSON"
    for bad in ('{"files": ["front.csv"]}', '{"files": {"front.csv": 3}}', "[1, 2]", "{}"):
        manifest.write_text(bad)
        assert check_manifest(run_dir) == f"its {MANIFEST_FILE} is malformed", bad
    manifest.unlink()
    assert check_manifest(run_dir) == f"it has no {MANIFEST_FILE}"
    assert check_manifest(run_dir.parent / "absent") == f"it has no {MANIFEST_FILE}"


def test_check_output_directory_refuses_early_and_leaves_nothing_behind(
    tmp_path: Path, monkeypatch
) -> None:
    with pytest.raises(OutputError, match="must not be empty"):
        check_output_directory("  ")
    check_output_directory(tmp_path / "a" / "b" / "c")  # may be created: no error
    assert list(tmp_path.iterdir()) == []  # the probe is removed, nothing created
    monkeypatch.chdir(tmp_path)
    check_output_directory(tmp_path, whole=False)  # kept, not replaced: the cwd is fine
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OutputError, match="working directory"):
        check_output_directory(tmp_path)
