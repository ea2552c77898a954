"""Progress of :func:`mopg.experiments.tables.run_many` (:class:`Progress`) and its warning
lines."""

from __future__ import annotations

import sys
from typing import Any


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class Progress:
    """Progress of :func:`run_many` on a stream (stderr by default): a ``tqdm`` bar on a terminal
    (runs done / total, elapsed, ETA), one plain line per finished run otherwise, nothing but
    warnings when ``quiet``. Pass it as ``progress=``; :meth:`close` it at the end."""

    def __init__(
        self, *, quiet: bool = False, bar: bool | None = None, stream: Any = None, desc: str = ""
    ) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        isatty = getattr(self.stream, "isatty", None)
        self.use_bar = (bool(isatty and isatty()) if bar is None else bar) and not quiet
        self.desc = desc
        self._bar: Any = None

    def start(self, total: int, cached: int) -> None:
        """``total`` runs, of which ``cached`` were found in the cache."""
        if self.quiet:
            return
        if self.use_bar:
            import tqdm  # deferred: only a progress bar on a terminal needs it

            tqdm.tqdm.monitor_interval = 0  # no monitor thread (worker processes are forked)
            self._bar = tqdm.tqdm(
                total=total, initial=cached, unit="run", desc=self.desc or None,
                file=self.stream, dynamic_ncols=True, smoothing=0.0,
            )  # fmt: skip
        elif cached:
            self.write(f"  {cached} of {total} runs already in the cache")

    def __call__(self, summary: dict[str, Any]) -> None:
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(_describe(summary), refresh=False)
            self._bar.update(1)
            return
        self.write(f"  done {_describe(summary)}, {summary['wall_seconds']:.1f} s")

    def write(self, line: str) -> None:
        """One line on the stream, above the bar when there is one."""
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _describe(summary: dict[str, Any]) -> str:
    loss = summary.get("loss")
    loss_text = "n/a" if loss is None else f"{loss:.4e}"
    return (
        f"{summary.get('domain')} {summary.get('algorithm')} {summary.get('setting')} "
        f"seed {summary.get('seed')}: loss {loss_text}"
    )
