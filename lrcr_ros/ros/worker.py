"""One inference worker thread with a one-slot, newest-wins hand-off.

Subscription callbacks :meth:`LatestWorker.submit` a synchronised set and return at once. While the worker is
busy, at most one set waits; a newer set replaces it and the replaced one is counted in :attr:`dropped`. So
the node answers the most recent input and its memory does not grow with the input rate.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestWorker(Generic[T]):
    """Run ``process(item)`` on a background thread for the newest submitted item.

    An exception from ``process`` goes to ``on_error`` (and is counted in :attr:`failed`); the worker keeps
    serving the next item.
    """

    def __init__(self, process: Callable[[T], None], on_error: Callable[[T, BaseException], None],
                 name: str = "lrcr_ros-inference") -> None:
        self._process = process
        self._on_error = on_error
        self._cond = threading.Condition()
        self._waiting: T | None = None
        self._has_waiting = False
        self._busy = False
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self.submitted = 0
        self.dropped = 0
        self.processed = 0
        self.failed = 0

    def start(self) -> None:
        self._thread.start()

    def submit(self, item: T) -> bool:
        """Hand over ``item``; True when it replaced a waiting (never processed) item, which is then dropped."""
        with self._cond:
            replaced = self._has_waiting
            if replaced:
                self.dropped += 1
            self._waiting, self._has_waiting = item, True
            self.submitted += 1
            self._cond.notify()
            return replaced

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._busy

    def idle(self) -> bool:
        """Nothing running and nothing waiting."""
        with self._cond:
            return not self._busy and not self._has_waiting

    def stop(self, timeout: float = 5.0) -> None:
        """Finish the item in progress (the waiting one is discarded) and end the thread."""
        with self._cond:
            self._stopping = True
            self._waiting, self._has_waiting = None, False
            self._cond.notify()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._has_waiting and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                item, self._waiting, self._has_waiting = self._waiting, None, False
                self._busy = True
            try:
                self._process(item)  # type: ignore[arg-type]
                ok = True
            except Exception as exc:  # noqa: BLE001 - any failure of one item must not end the worker
                ok = False
                try:
                    self._on_error(item, exc)  # type: ignore[arg-type]
                except Exception:  # noqa: BLE001 - a failing error handler must not end the worker either
                    pass
            finally:
                with self._cond:
                    self._busy = False
                    if ok:
                        self.processed += 1
                    else:
                        self.failed += 1
