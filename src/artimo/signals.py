"""The signals that end a command: SIGTERM and SIGHUP raise :class:`Terminated` (like Ctrl-C's
KeyboardInterrupt) so that the same clean-up runs: the servo stream turns torque off, the viewer
writes a recording in progress. While torque goes off, all three are ignored.

In the core layer because both the viewer (``artimo.sim.live``) and the servo streamer
(``artimo.hw_bridge``) use it."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["TERMINATING", "Terminated", "signals_blocked", "terminating_signals_raise"]


class Terminated(KeyboardInterrupt):
    """Raised in the main thread on SIGTERM or SIGHUP so that the same clean-up as Ctrl-C runs.

    ``signum`` is the signal; a CLI exits with 128 + it (143 for SIGTERM, 129 for SIGHUP)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signal.Signals(signum).name}")
        self.signum = int(signum)


#: signals that end a stream like Ctrl-C (SIGHUP: the terminal or SSH connection went away)
TERMINATING = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def terminating_signals_raise() -> Iterator[None]:
    """Within: SIGTERM and SIGHUP raise :class:`Terminated` in the main thread (restored after)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in TERMINATING}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def signals_blocked() -> Iterator[None]:
    """Ignore SIGINT/SIGTERM/SIGHUP while torque goes off, so a second Ctrl-C cannot interrupt it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, *TERMINATING)}
    try:
        yield
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
