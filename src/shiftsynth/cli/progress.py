"""Progress bars (rich) for long stages; silent when stderr is not a terminal."""

from __future__ import annotations

import sys
from contextlib import contextmanager

__all__ = ["progress_bar", "stage_status"]


@contextmanager
def progress_bar(description: str, *, enabled: bool | None = None):
    """Yield a callback ``update(fraction)`` that drives a transient rich progress bar.

    The bar appears only after two seconds, so short stages print nothing.
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        yield lambda fraction: None
        return
    import time

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    progress = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    start = time.perf_counter()
    state = {"task": None}

    def update(fraction: float) -> None:
        if state["task"] is None:
            if time.perf_counter() - start < 2.0:
                return
            progress.start()
            state["task"] = progress.add_task(description, total=1.0)
        progress.update(state["task"], completed=fraction)

    try:
        yield update
    finally:
        if state["task"] is not None:
            progress.stop()


@contextmanager
def stage_status(*, enabled: bool | None = None):
    """Yield a callback ``update(text)`` that prints each stage as it starts, dimmed, on stderr.

    Plain lines rather than a live display, so that the progress bars of long
    stages (one live display at a time) can still appear. Silent when stderr is
    not a terminal.
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        yield lambda text: None
        return
    import time

    from rich.console import Console
    from rich.markup import escape

    console = Console(stderr=True, highlight=False)
    start = time.perf_counter()
    yield lambda text: console.print(f"[dim]{time.perf_counter() - start:6.1f} s  {escape(text)}[/dim]")
