"""Progress display for long work: a tqdm bar on a terminal, silence elsewhere.

The bar (trials done, rate, time left) goes to standard error and is shown only when both
standard output and standard error are terminals and ``quiet`` is False, so logs, pipes and
CI output stay clean.
Messages printed through :meth:`Progress.write` do not tear the bar.
"""

from __future__ import annotations

import sys

from tqdm.auto import tqdm


def is_terminal(stream=None) -> bool:
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """Counter of finished work items; a tqdm bar when interactive, nothing otherwise.

    ``quiet`` silences the bar and :meth:`write` messages (results printed by the caller
    are not affected).
    """

    def __init__(self, total: int, desc: str = "", quiet: bool = False, unit: str = "trial", initial: int = 0):
        self.quiet = quiet
        self.total = total
        self.done = initial
        self._bar = None
        if not quiet and is_terminal(sys.stdout) and is_terminal(sys.stderr) and total > 0:
            self._bar = tqdm(total=total, initial=initial, desc=desc, unit=unit, dynamic_ncols=True, leave=True)

    @property
    def active(self) -> bool:
        return self._bar is not None

    def update(self, n: int = 1, **postfix) -> None:
        self.done += n
        if self._bar is not None:
            if postfix:
                self._bar.set_postfix(postfix, refresh=False)
            self._bar.update(n)

    def write(self, message: str) -> None:
        """Print an informational line (to stdout), unless quiet."""
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.write(message, file=sys.stdout)
        else:
            print(message, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
