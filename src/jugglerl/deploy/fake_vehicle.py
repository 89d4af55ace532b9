"""A scripted fake vehicle: streams state at a fixed rate (for loopback tests and benchmarks).

The drone hovers near (0, 0, 1) m swaying along x with velocity ``sway_amp * sin(2 pi f t)``; the
ball bounces on the racket 0.7 m high (ballistic arcs). States are sent with deadlines on the
monotonic clock, so the stream has no drift either.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from jugglerl.deploy.lcp import StateMsg


@dataclass(frozen=True)
class FakeVehicleConfig:
    """The scripted state stream."""

    rate_hz: float = 200.0
    """State messages per second."""
    sway_amp: float = 0.5
    """Amplitude of the drone's x velocity, m/s."""
    sway_hz: float = 1.0
    """Frequency of the sway, Hz."""
    bounce_height: float = 0.7
    """Ball apex above the racket, m."""

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 10000:
            raise ValueError(f"FakeVehicleConfig.rate_hz must be in (0, 10000] (got {self.rate_hz})")


def scripted_state(t: float, cfg: FakeVehicleConfig) -> StateMsg:
    """The fake vehicle's state at time ``t`` (s)."""
    w = 2.0 * math.pi * cfg.sway_hz
    vx = cfg.sway_amp * math.sin(w * t)
    x = cfg.sway_amp / w * (1.0 - math.cos(w * t))
    g = 9.81
    v0 = math.sqrt(2.0 * g * cfg.bounce_height)
    tb = (t % (2.0 * v0 / g))
    bz = 1.055 + v0 * tb - 0.5 * g * tb * tb
    return StateMsg((x, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (vx, 0.0, 0.0), (0.0, 0.0, 0.0), (x, 0.0, bz),
                    (vx, 0.0, v0 - g * tb))


class FakeVehicle(threading.Thread):
    """Streams ``scripted_state`` through ``sender.send(msg, stamp_ns)`` until ``stop()``.

    ``t`` in the script is seconds since ``start()``; each message is stamped at send time. ``corrupt``
    (if given) maps the message index to raw bytes to send instead (bad-input tests).
    """

    def __init__(self, sender, cfg: FakeVehicleConfig | None = None, seconds: float | None = None,
                 corrupt=None) -> None:
        super().__init__(daemon=True)
        self.sender, self.cfg, self.seconds, self.corrupt = sender, cfg or FakeVehicleConfig(), seconds, corrupt
        self._halt = threading.Event()
        self.sent = 0
        self.t0_ns = 0

    def stop(self) -> None:
        self._halt.set()

    def run(self) -> None:
        period = 1.0 / self.cfg.rate_hz
        t0 = time.monotonic()
        self.t0_ns = time.time_ns()
        k = 0
        while not self._halt.is_set():
            deadline = t0 + k * period
            if self.seconds is not None and deadline - t0 >= self.seconds:
                break
            delay = deadline - time.monotonic()
            if delay > 0 and self._halt.wait(delay):
                break
            raw = self.corrupt(k) if self.corrupt is not None else None
            try:
                if raw is not None:
                    self.sender.send_raw(raw)
                else:
                    self.sender.send(scripted_state(k * period, self.cfg))
            except (ConnectionRefusedError, BrokenPipeError, ConnectionResetError):
                pass
            self.sent += 1
            k += 1
