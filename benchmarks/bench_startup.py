"""Start-up of an exact run, as ratios measured in one run.

1. ``mopg run lqg2 ra`` as a whole process against ``python -c "import numpy, scipy.linalg"``
   (the floor any scientific-Python command pays), interleaved, median of ``--repeat`` runs each.
2. ``wall_seconds`` of that run (what result.json reports) against a second, warm call of the
   same run in the same process: the first must not pay for imports or compilation.

``python benchmarks/bench_startup.py [--repeat 7]`` prints both ratios; quote them from an idle
machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WARM = """
import json, sys, tempfile
from mopg.experiments.configs import resolve
from mopg.experiments.runner import run
first = run(resolve("lqg2", "ra")).summary["wall_seconds"]
second = run(resolve("lqg2", "ra")).summary["wall_seconds"]
print(json.dumps({"first": first, "second": second}))
"""


def _seconds(argv: list[str], cwd: str) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    floor, run = [], []
    with tempfile.TemporaryDirectory() as tmp:
        mopg = [sys.executable, "-m", "mopg.cli", "run", "lqg2", "ra", "--out", str(Path(tmp, "r"))]
        base = [sys.executable, "-c", "import numpy, scipy.linalg"]
        _seconds(base, tmp), _seconds(mopg, tmp)  # file-system caches warm
        for _ in range(args.repeat):
            floor.append(_seconds(base, tmp))
            run.append(_seconds(mopg, tmp))
        warm = [json.loads(subprocess.run([sys.executable, "-c", WARM], cwd=tmp, check=True,
                                          capture_output=True, text=True).stdout)
                for _ in range(args.repeat)]  # fmt: skip
    f, r = statistics.median(floor), statistics.median(run)
    first = statistics.median(w["first"] for w in warm)
    second = statistics.median(w["second"] for w in warm)
    print(f"python -c 'import numpy, scipy.linalg': {f:.3f} s (median of {args.repeat})")
    print(f"mopg run lqg2 ra, whole process:       {r:.3f} s  -> {r / f:.2f}x the floor")
    print(f"wall_seconds, first call:              {first:.4f} s")
    print(
        f"wall_seconds, second (warm) call:      {second:.4f} s  -> first/second {first / second:.2f}"
    )


if __name__ == "__main__":
    main()
