"""The run's progress: a tqdm bar on a terminal, plain lines in a log file.

On by default only on a terminal; a Snakemake job asks for it explicitly and gets,
in its log, one line at most every LOG_INTERVAL_S seconds (and one at the end):
how far the run is, how long it has taken and about how long is left.
"""

import sys
import time

from tqdm import tqdm

LOG_INTERVAL_S = 60.0   # a 25-minute reference flow writes about 25 lines


class Progress:
    """sim.run calls update(steps done, text); close() at the end."""

    def __init__(self, total, label="", enabled=None, stream=None, log_interval_s=LOG_INTERVAL_S):
        stream = stream or sys.stderr
        tty = bool(getattr(stream, "isatty", lambda: False)())
        enabled = tty if enabled is None else bool(enabled)
        self.total = int(total)
        self.label = label
        self.stream = stream
        self.interval_s = float(log_interval_s)
        self.lines = enabled and not tty    # a log file: lines, not a redrawn bar
        self.bar = None
        self.t0 = self.last = time.perf_counter()
        self.done = 0
        if not self.lines:
            self.bar = tqdm(total=self.total, desc=label, unit="step", file=stream,
                            disable=not enabled, mininterval=0.2, dynamic_ncols=True)

    def update(self, done, extra=""):
        self.done = int(done)
        if self.bar is not None:
            self.bar.update(self.done - self.bar.n)
            if extra:
                self.bar.set_postfix_str(extra, refresh=False)
            return
        now = time.perf_counter()
        if now - self.last >= self.interval_s or self.done >= self.total:
            self.last = now
            self._line(now, extra)

    def _line(self, now, extra):
        elapsed = now - self.t0
        frac = self.done / self.total if self.total else 1.0
        left = elapsed * (1.0 - frac) / frac if frac > 0 else float("nan")
        text = f", {extra}" if extra else ""
        self.stream.write(f"{self.label}: {self.done}/{self.total} steps ({100 * frac:.0f} %){text}, "
                          f"{elapsed:.0f} s elapsed, about {left:.0f} s left\n")
        self.stream.flush()

    def close(self):
        if self.bar is not None:
            self.bar.close()
