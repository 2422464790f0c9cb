"""Progress bars on stderr (tqdm): redrawn on a terminal, silent in a log file."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress(label: str, total: float, unit: str = "s"):
    """A progress bar on stderr, in simulated seconds; silent when stderr is not a terminal (a
    log file gets no redraws)."""
    return tqdm(
        total=total,
        desc=f"{label:8s}",
        unit=unit,
        file=sys.stderr,
        disable=None,
        leave=False,
        bar_format="{desc} |{bar:30}| {n:6.2f}/{total:.1f} {unit} [{elapsed}<{remaining}]",
    )
