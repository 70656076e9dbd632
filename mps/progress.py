"""A small progress bar on stderr (on by default only on a terminal)."""

import sys
import time


class Progress:
    def __init__(self, total, label="", enabled=None, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total = max(float(total), 1e-300)
        self.label = label
        self.t0 = time.perf_counter()
        self._last = -1.0

    def update(self, done, extra=""):
        if not self.enabled:
            return
        now = time.perf_counter()
        frac = min(done / self.total, 1.0)
        if now - self._last < 0.2 and frac < 1.0:
            return
        self._last = now
        elapsed = now - self.t0
        eta = elapsed * (1.0 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  "
                          f"{elapsed:6.1f}s elapsed, {eta:6.1f}s left {extra}")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
