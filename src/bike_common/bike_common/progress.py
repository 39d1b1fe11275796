"""The progress bar of ``bike``'s long commands (experiment, campaign, tune-pid).

tqdm on stderr, drawn only where stderr is a terminal (``disable=None``): a log file or a pipe
gets no bar lines; the command's results stay on stdout either way.
"""

from __future__ import annotations

import sys


def progress_bar(total: float, unit: str, desc: str, enabled: bool = True, **kwargs):
    """A ``tqdm`` bar on stderr (a context manager; ``update(n)``), silent off a terminal or
    when ``enabled`` is False."""
    from tqdm import tqdm

    tqdm.monitor_interval = 0   # no monitor thread (the local pools fork)
    return tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, dynamic_ncols=True,
                disable=None if enabled else True, **kwargs)
