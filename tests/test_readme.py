"""Every ``mopg`` command of the README runs, so that no example can go stale (issue 12, item 8).

The commands are read from the README's ```bash blocks (lines starting with ``mopg``, trailing
``# comments`` removed) and run in order in one temporary directory, so a command may use the run
directory an earlier one wrote. The cheap ones run by default; those listed in :data:`SLOW`
(minutes of learning, full reproductions) run with ``-m slow``, and a default-run command that
reads a run directory of a slow one is skipped with it. Each must exit 0.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

#: Substrings of the README commands that take minutes (run with ``-m slow``).
SLOW = (
    "reproduce table1",
    "reproduce table2",
    "reproduce table3",
    "reproduce figures",
    "run dam2 sdp",
    "run dam2 ra",
    "run dam2 mofqi",
    "run lqg2 ra --setting",
    "run lqg2 pfa --setting sampled",
    "evaluate dam2",
    "gym:mo-mountaincarcontinuous-v0 ra",
    "gym:mo-halfcheetah-v5",
    "gym:water-reservoir-v0 pmga",
)
#: Commands that need a cluster or a file the README does not make.
NEVER = ("--backend ray", "--config my.toml")


def readme_commands() -> list[str]:
    """The ``mopg`` command lines of the README's bash blocks, in order."""
    out, inside = [], False
    for line in README.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            inside = line.strip() == "```bash"
            continue
        text = line.strip()
        if inside and text.startswith("mopg "):
            out.append(re.sub(r"\s+#.*$", "", text))
    return out


def _is_slow(cmd: str) -> bool:
    return any(s in cmd for s in SLOW)


def _run(cmd: str, cwd: Path) -> subprocess.CompletedProcess:
    argv = shlex.split(cmd)
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run(
        [sys.executable, "-m", "mopg.cli", *argv[1:]],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=1800,
    )  # fmt: skip


def _run_dirs(cmd: str) -> list[str]:
    """Run directories a command reads (``runs/...`` arguments that are not its ``--out``)."""
    argv = shlex.split(cmd)
    outs = {argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--out"}
    return [a for a in argv if a.startswith("runs/") and a not in outs]


def _check_all(tmp_path: Path, *, slow: bool) -> None:
    if importlib.util.find_spec("mo_gymnasium") is None:
        pytest.skip("mo_gymnasium is not installed")
    ran = 0
    for cmd in readme_commands():
        if any(s in cmd for s in NEVER) or (_is_slow(cmd) and not slow):
            continue
        if "halfcheetah" in cmd and importlib.util.find_spec("mujoco") is None:
            continue
        if any(not (tmp_path / d).exists() for d in _run_dirs(cmd)):
            assert not slow, f"{cmd!r} reads a run directory that no earlier command wrote"
            continue  # made by a slow command
        proc = _run(cmd, tmp_path)
        assert proc.returncode == 0, f"{cmd!r} failed: {proc.stderr.strip()[-500:]}"
        ran += 1
    assert ran > 0


def test_readme_lists_commands():
    cmds = readme_commands()
    assert len(cmds) > 20 and all(c.startswith("mopg ") for c in cmds)
    assert any("gym:mo-mountaincarcontinuous-v0" in c for c in cmds)
    assert any("gym:mo-halfcheetah-v5" in c for c in cmds)


def test_cheap_readme_commands_run(tmp_path):
    _check_all(tmp_path, slow=False)


@pytest.mark.slow
def test_every_readme_command_runs(tmp_path):
    _check_all(tmp_path, slow=True)
