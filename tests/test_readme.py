"""Every ``mopg`` command of the README runs, so that no example can go stale (issue 12, item 8).

The commands are read from the README's ```bash blocks (lines starting with ``mopg``, trailing
``# comments`` removed) and run in order in one temporary directory, so a command may use the run
directory an earlier one wrote. Each must exit 0. The default run executes every one of them but
those of :data:`NEVER`; the long ones (minutes of learning, full reproductions) at reduced sizes,
with the arguments of :data:`REDUCED` appended (a later ``--set key=value``, ``--episodes`` or
``--only`` wins over the README's). ``-m slow`` runs every command as printed.

Reservoir losses are measured against the SDP reference fronts (200,000 evaluation episodes,
docs/sdp.md), cached under ``$MOPG_CACHE_DIR/sdp``, else ``~/.cache/mopg/sdp``. The commands run
with this process's environment, so they share that cache with every other test and with the
user's runs: a reference front is computed once per machine (on a clean cache about 7 s for dam2
and 20–35 s for dam3 on the 2-core reference machine, measured 2026-12-20), never once per command.
The reduced SDP runs store their own small fronts there too (a few kilobytes, one key each).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

#: A smaller SDP model and evaluation (the reference front it is measured against stays the
#: cached default one).
SDP_SMALL = "--set storage_nodes=11 release_nodes=11 inflow_nodes=5 eval_episodes=500"

#: Arguments appended to a README command that contains the key (at most one key per command),
#: so that the default run executes it in seconds; measured on the 2-core machine, 2026-12-20.
REDUCED: dict[str, str] = {
    # 400 episodes per estimate until the front is followed
    "run lqg2 pfa --setting sampled": "--set max_opt_iter=20 max_points=5 episodes=50",  # 3.4 s
    # 0.7 s: a front of its own; at full size the README's command computes the reference
    # front itself (the same cache key), so on a clean cache both sizes take its 7 s
    "run dam2 sdp": SDP_SMALL,
    "run dam3 sdp": SDP_SMALL,
    "run dam2 ra": "--set directions=2 max_iter=2 eval_episodes=100",  # 7 s, most of it compiling
    "run dam2 mofqi": "--set n_samples=500 n_iterations=2 n_estimators=5 n_tuples=1000 "
    "weight_divisions=2 eval_episodes=100 n_jobs=1",  # 3 s
    "gym:mo-mountaincarcontinuous-v0 ra": "--set directions=2 episodes=5 max_iter=2 "
    "max_steps=20000 eval_episodes=2",  # 2 s each (default 2 million steps, long 80 million)
    # every one of the 1001 points of PMGA's returned front is estimated (`episodes`) and
    # evaluated (`eval_episodes`) on the environment's one-step-at-a-time loop: 178 s as
    # printed, 70 s with episodes=2 eval_episodes=2 at its 100-step horizon, 4.6 s at 10 steps
    "gym:water-reservoir-v0 pmga": "--set domain.horizon=10 iterations=1 vertex_iters=1 "
    "episodes=2 eval_episodes=1",
    "gym:mo-halfcheetah-v5": "--set directions=1 episodes=4 max_iter=1 max_steps=2400",  # mujoco
    "gym:mo-hopper-2d-v4": "--set directions=1 episodes=4 max_iter=1 max_steps=2400",  # mujoco
    "reproduce table1": "--only 'RA ex. 2-obj' --seeds 1",  # 0.7 s
    "reproduce table2": "--only 'RA 2-obj' --seeds 1",  # 25 s
    "reproduce table3": "--only '#steps = 50' --seeds 1",  # 3.6 s
    # Fig. 6 (a) alone: one exact LQG RA run (Fig. 8 draws five full reservoir runs)
    "reproduce figures": "--only fig6a",  # 3 s
}
#: Commands that need a cluster or a file the README does not make, or MuJoCo runs of an hour
#: that no option of ``mopg reproduce`` shortens (tests/test_tables.py checks the table's cells).
NEVER = ("--backend ray", "--config my.toml", "reproduce mujoco")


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


def reduced(cmd: str) -> str:
    """``cmd`` with the arguments of its :data:`REDUCED` entry appended (``cmd`` when none)."""
    extra = [args for key, args in REDUCED.items() if key in cmd]
    assert len(extra) <= 1, f"{cmd!r} matches several REDUCED entries"
    return f"{cmd} {extra[0]}" if extra else cmd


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


def _check_all(tmp_path: Path, *, full: bool) -> None:
    if importlib.util.find_spec("mo_gymnasium") is None:
        pytest.skip("mo_gymnasium is not installed")
    ran, failed = 0, []
    for cmd in readme_commands():
        if any(s in cmd for s in NEVER):
            continue
        if ("halfcheetah" in cmd or "hopper" in cmd) and importlib.util.find_spec("mujoco") is None:
            continue
        missing = [d for d in _run_dirs(cmd) if not (tmp_path / d).exists()]
        assert not missing, f"{cmd!r} reads {missing}, which no earlier command wrote"
        line = cmd if full else reduced(cmd)
        proc = _run(line, tmp_path)
        if proc.returncode != 0:
            failed.append(f"{line!r} exited {proc.returncode}: {proc.stderr.strip()[-500:]}")
        ran += 1
    assert not failed, "\n".join(failed)
    assert ran > 20


def test_readme_lists_commands():
    cmds = readme_commands()
    assert len(cmds) > 20 and all(c.startswith("mopg ") for c in cmds)
    assert any("gym:mo-mountaincarcontinuous-v0" in c for c in cmds)
    assert any("gym:mo-halfcheetah-v5" in c for c in cmds)
    for cmd in cmds:
        reduced(cmd)  # no command matches two entries
        shlex.split(reduced(cmd))  # and the reduction parses


def test_every_readme_command_runs_reduced(tmp_path):
    _check_all(tmp_path, full=False)


@pytest.mark.parametrize("q", [2, 3])
def test_sdp_writes_its_front(tmp_path, q):
    """``mopg run damQ sdp`` writes ``result.json`` and ``front.csv`` (one row per weight of the
    default grid: 11 for dam2, 28 for dam3), with a loss against the cached reference front."""
    cmd = reduced(f"mopg run dam{q} sdp --out runs/sdp")
    proc = _run(cmd, tmp_path)
    assert proc.returncode == 0, f"{cmd!r} failed: {proc.stderr.strip()[-500:]}"
    out = tmp_path / "runs" / "sdp"
    assert (out / "result.json").is_file() and (out / "front.csv").is_file()
    summary = json.loads((out / "result.json").read_text(encoding="utf-8"))
    assert summary["domain"] == f"dam{q}" and summary["algorithm"] == "sdp"
    loss = summary["loss"]
    assert isinstance(loss, float) and math.isfinite(loss) and loss >= 0, loss
    with open(out / "front.csv", newline="") as fh:
        header, *rows = list(csv.reader(fh))
    assert header[:q] == [f"J{i}" for i in range(1, q + 1)]
    assert len(rows) == {2: 11, 3: 28}[q] and all(len(r) == len(header) for r in rows)
    assert "loss" in proc.stdout


@pytest.mark.slow
def test_every_readme_command_runs(tmp_path):
    _check_all(tmp_path, full=True)
