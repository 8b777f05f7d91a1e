"""Progress of long work on a terminal (tqdm on stderr); nothing when piped, in tests or for ``--json``."""

from __future__ import annotations

import sys

__all__ = ["progress_bar", "terminal"]


def terminal() -> bool:
    """Whether stderr is an interactive terminal (the only place a progress bar is drawn)."""
    return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


def progress_bar(total: int, desc: str, enabled: bool):
    """A tqdm bar of ``total`` steps on stderr, or a silent stand-in when not ``enabled``.

    Use ``bar.update()`` after each step, ``bar.set_postfix_str(text)`` to say
    what runs, and ``bar.close()`` (or a ``with`` block) at the end.
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, file=sys.stderr, unit="step",
                dynamic_ncols=True)
