"""Progress bars only on a terminal: a log file or a pipe gets no carriage-return frames.

Every stage makes its bars here (tqdm underneath, imported only when a bar is made).
"""

from __future__ import annotations

import sys


def on_terminal() -> bool:
    """True when standard error is an interactive terminal."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # closed or replaced stream
        return False


def progress_bar(iterable=None, *, disable: bool = False, **kwargs):
    """``tqdm(iterable, **kwargs)``, disabled when asked or when standard error is not a terminal."""
    from tqdm import tqdm

    return tqdm(iterable, disable=bool(disable) or not on_terminal(), **kwargs)
