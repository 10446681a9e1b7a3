"""Ctrl-C held back over a few statements that must run whole.

Why: a checkpoint says "the state before step k". If SIGINT lands between Adam's update and the
projection (or inside the update, between two leaves), the leaves already hold part of step k while
the saved step count says it has not run, and the resumed run applies it again. Holding the signal
over the update makes "before step k" or "after step k" the only states an interrupt can see.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from types import FrameType
from typing import Iterator


@contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Run the block whole: a SIGINT that arrives inside it is handed to the handler that was in place
    (Python's default raises KeyboardInterrupt) when the block ends, also when it ends by an exception.

    Only the main thread receives signals (and may install a handler), so elsewhere it does nothing; so
    too where SIGINT is ignored or left to the operating system (no Python handler to hand it to)."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return
    arrived: list[FrameType | None] = []
    signal.signal(signal.SIGINT, lambda signum, frame: arrived.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if arrived:
            previous(signal.SIGINT, arrived[0])
