"""The run's progress bar: tqdm on stderr (on by default only on a terminal)."""

import sys

from tqdm import tqdm


class Progress:
    """sim.run calls update(steps done, text); a thin adapter over tqdm."""

    def __init__(self, total, label="", enabled=None, stream=None):
        stream = stream or sys.stderr
        enabled = stream.isatty() if enabled is None else enabled
        self.bar = tqdm(total=int(total), desc=label, unit="step", file=stream, disable=not enabled,
                        mininterval=0.2, dynamic_ncols=True)

    def update(self, done, extra=""):
        self.bar.update(int(done) - self.bar.n)
        if extra:
            self.bar.set_postfix_str(extra, refresh=False)

    def close(self):
        self.bar.close()
