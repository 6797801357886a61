"""Counters, latency and rate of the stereo node, throttled logging, and their /diagnostics message.

:class:`NodeStats` is thread-safe (callbacks and the worker both write it) and holds only bounded windows.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field

# error kinds counted under ``errors.<kind>`` (the image_codec kinds plus the node's own)
ERROR_KINDS = ("unsupported_encoding", "zero_size", "step_too_small", "data_too_short", "non_finite", "undecodable",
               "size_mismatch", "invalid_image", "inference", "camera_info_mismatch", "no_calibration",
               "rectification")


@dataclass
class StatsSnapshot:
    """A consistent copy of the counters at one moment (what one DiagnosticStatus reports)."""

    counters: dict[str, int]
    errors: dict[str, int]
    latency_ms_last: float
    latency_ms_mean: float
    latency_ms_max: float
    output_rate_hz: float
    last_error: str
    seconds_since_input: float
    seconds_since_output: float
    extra: dict[str, str] = field(default_factory=dict)
    sync_wait_ms_last: float = 0.0  # the last set: from its first message arriving to its last
    sync_last_slot: str = ""  # the slot whose message completed that set

    @property
    def errors_total(self) -> int:
        return sum(self.errors.values())


class NodeStats:
    """Counters (``count``), error kinds (``error``) and the latency / output-rate windows (``output``)."""

    def __init__(self, window: int = 50, rate_window_s: float = 5.0, clock=time.monotonic) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._latencies: deque[float] = deque(maxlen=window)
        self._outputs: deque[float] = deque(maxlen=10_000)
        self._rate_window_s = rate_window_s
        self.counters: dict[str, int] = {}
        self.errors: dict[str, int] = {k: 0 for k in ERROR_KINDS}
        self.last_error = ""
        self._started = clock()
        self._last_input: float | None = None
        self._last_output: float | None = None
        self._sync_wait_ms = 0.0
        self._sync_last_slot = ""

    def count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self.counters[key] = self.counters.get(key, 0) + n
            if key == "messages_received":
                self._last_input = self._clock()

    def error(self, kind: str, message: str) -> None:
        with self._lock:
            self.errors[kind] = self.errors.get(kind, 0) + 1
            self.last_error = f"{kind}: {message}"

    def synced(self, arrivals: dict[str, float]) -> None:
        """A set completed; ``arrivals``: when each slot's message of it arrived (monotonic seconds). Records how
        long the set waited for its last message, and which slot that was (a late topic or a stalled
        transport, against a slow pipeline)."""
        if not arrivals:
            return
        last = max(arrivals, key=arrivals.__getitem__)
        with self._lock:
            self._sync_wait_ms = (arrivals[last] - min(arrivals.values())) * 1000.0
            self._sync_last_slot = last

    def output(self, latency_s: float) -> None:
        now = self._clock()
        with self._lock:
            self._latencies.append(latency_s * 1000.0)
            self._outputs.append(now)
            self._last_output = now

    def snapshot(self) -> StatsSnapshot:
        now = self._clock()
        with self._lock:
            lat = list(self._latencies)
            while self._outputs and now - self._outputs[0] > self._rate_window_s:
                self._outputs.popleft()
            span = min(self._rate_window_s, now - self._started)
            rate = len(self._outputs) / span if span > 0 else 0.0
            return StatsSnapshot(
                counters=dict(self.counters), errors=dict(self.errors),
                latency_ms_last=lat[-1] if lat else 0.0,
                latency_ms_mean=sum(lat) / len(lat) if lat else 0.0,
                latency_ms_max=max(lat) if lat else 0.0,
                output_rate_hz=rate, last_error=self.last_error,
                seconds_since_input=now - (self._last_input if self._last_input is not None else self._started),
                seconds_since_output=now - (self._last_output if self._last_output is not None else self._started),
                sync_wait_ms_last=self._sync_wait_ms, sync_last_slot=self._sync_last_slot)


class Throttle:
    """Per-key log throttling: :meth:`ready` is True at most once per ``period_s`` for each key; the calls it
    swallowed in between are returned the next time, so a log line can say how many were suppressed."""

    def __init__(self, period_s: float = 5.0, clock=time.monotonic) -> None:
        self.period_s = period_s
        self._clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._lock = threading.Lock()

    def ready(self, key: str) -> tuple[bool, int]:
        now = self._clock()
        with self._lock:
            last = self._last.get(key)
            if last is None or now - last >= self.period_s:
                self._last[key] = now
                return True, self._suppressed.pop(key, 0)
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False, 0


def status_level(snap: StatsSnapshot, previous_errors: int, silent_after_s: float) -> tuple[int, str]:
    """(level, summary) for a DiagnosticStatus: 0 OK, 1 WARN (new errors, or no input / output for a while)."""
    if snap.errors_total > previous_errors:
        return 1, f"{snap.errors_total - previous_errors} bad input(s) or failure(s) since the last report: " \
                  f"{snap.last_error}"
    if snap.seconds_since_input > silent_after_s:
        return 1, f"no input for {snap.seconds_since_input:.1f} s (check topic names and QoS)"
    if snap.counters.get("messages_received", 0) and snap.seconds_since_output > silent_after_s:
        return 1, f"inputs arrive but no output for {snap.seconds_since_output:.1f} s (stamps do not match?)"
    return 0, f"ok, {snap.output_rate_hz:.2f} Hz, latency {snap.latency_ms_mean:.1f} ms"


def key_values(snap: StatsSnapshot) -> list[tuple[str, str]]:
    """The (key, value) strings of the status: counters, errors by kind, latency and rate."""
    kv = [("output_rate_hz", f"{snap.output_rate_hz:.3f}"),
          ("latency_ms_last", f"{snap.latency_ms_last:.2f}"),
          ("latency_ms_mean", f"{snap.latency_ms_mean:.2f}"),
          ("latency_ms_max", f"{snap.latency_ms_max:.2f}"),
          ("seconds_since_input", f"{snap.seconds_since_input:.2f}"),
          ("seconds_since_output", f"{snap.seconds_since_output:.2f}"),
          ("sync_wait_ms_last", f"{snap.sync_wait_ms_last:.2f}"),
          ("sync_last_slot", snap.sync_last_slot)]
    kv += [(k, str(v)) for k, v in sorted(snap.counters.items())]
    kv.append(("errors_total", str(snap.errors_total)))
    kv += [(f"errors.{k}", str(v)) for k, v in sorted(snap.errors.items())]
    kv.append(("last_error", snap.last_error))
    kv += sorted(snap.extra.items())
    return kv


def diagnostic_array(snap: StatsSnapshot, name: str, hardware_id: str, stamp, level: int, message: str):
    """A diagnostic_msgs/DiagnosticArray with one status for this node."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    status = DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in key_values(snap)])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = stamp
    return arr
