"""The import graph is a stack (pyproject.toml ``[tool.importlinter]``): ``lint-imports`` keeps
every contract, and the only in-function imports of mopg defer an optional or heavy dependency,
each with its reason on the line."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "mopg"


def test_import_linter_keeps_every_contract() -> None:
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    proc = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert re.search(r"Contracts: (\d+) kept, 0 broken", proc.stdout)


def test_deferred_imports_say_why() -> None:
    inner = re.compile(r"^\s+(from mopg|import mopg)")
    bare = [
        f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
        for p in sorted(SRC.rglob("*.py"))
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if inner.match(line) and "# deferred:" not in line
    ]
    assert not bare, "in-function imports of mopg without a '# deferred: reason':\n" + "\n".join(
        bare
    )
