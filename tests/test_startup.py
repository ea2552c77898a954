"""A run imports only what it uses: an exact ``mopg run lqg2 ra`` in a fresh interpreter loads
neither numba (compiled kernels), matplotlib (drawing), gymnasium (``gym:`` domains), ray
(``--backend ray``), scikit-learn (fitted-Q baselines) nor scipy.stats / scipy.sparse."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("numba", "matplotlib", "gymnasium", "mo_gymnasium", "ray", "sklearn", "scipy.stats",
         "scipy.sparse", "torch")  # fmt: skip

SCRIPT = """
import json, sys
from mopg.cli import main
status = main(sys.argv[1:])
print(json.dumps({"status": status, "modules": sorted(sys.modules)}))
"""


def _modules_after(*argv: str, cwd) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", SCRIPT, *argv], cwd=cwd, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == 0, proc.stderr
    return set(out["modules"])


def test_exact_lqg_run_imports_nothing_heavy(tmp_path):
    loaded = _modules_after("run", "lqg2", "ra", "--out", str(tmp_path / "r"), cwd=tmp_path)
    assert "mopg.algorithms.radial" in loaded
    assert not [m for m in HEAVY if m in loaded]


def test_show_config_of_a_reservoir_baseline_imports_nothing_heavy(tmp_path):
    loaded = _modules_after("run", "dam2", "pfa", "--show-config", cwd=tmp_path)
    assert not [m for m in HEAVY if m in loaded]
