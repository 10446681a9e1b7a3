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
from typing import Iterator


@contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Run the block whole: a SIGINT that arrives inside it raises KeyboardInterrupt at its end.

    Only the main thread receives signals (and may install a handler), so elsewhere it does nothing.
    A handler other than Python's default one (someone else's) is left in place."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    arrived: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: arrived.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if arrived:
        raise KeyboardInterrupt
