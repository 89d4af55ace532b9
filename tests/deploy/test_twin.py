"""The real-time twin loop (``deploy.twin.run_paced``): the frozen-world wait and the paced sub-steps."""

from __future__ import annotations

import socket
import time

import pytest

from jugglerl.deploy.twin import SimVehicleConfig, run_paced


class _Source:
    """A command source whose command 'arrives' at the ``arrive``-th drain (a real socket for select)."""

    def __init__(self, arrive: int | None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.arrive, self.drains, self.latest = arrive, 0, None

    def fileno(self) -> int:
        return self.sock.fileno()

    def drain(self, on_message=None) -> int:
        self.drains += 1
        if self.latest is None and self.arrive is not None and self.drains >= self.arrive:
            self.latest = "command"
            return 1
        return 0

    def close(self) -> None:
        self.sock.close()


def test_frozen_world_publishes_until_the_first_command_then_paces_every_step():
    rx = _Source(arrive=3)
    frozen, steps, times = [], [], []
    try:
        t_start = time.monotonic()
        run = run_paced(rx, 0.01, 5, 5.0, lambda: frozen.append(rx.latest),
                        lambda k: steps.append(k) or times.append(time.monotonic()) or False)
    finally:
        rx.close()
    assert frozen == [None, None, None]  # published every wait tick until the command came
    assert steps == [1, 2, 3, 4, 5]
    assert run.t0 >= t_start and run.late_steps >= 0
    for k, t in enumerate(times, start=1):  # sub-step k runs after deadline k - 1 (t0 for the first)
        assert t >= run.t0 + (k - 1) * 0.01 - 1e-6
    assert time.monotonic() >= run.t0 + 5 * 0.01  # the last deadline is waited for


def test_a_step_returning_true_ends_the_run():
    rx = _Source(arrive=1)
    steps = []
    try:
        run_paced(rx, 0.001, 100, 5.0, lambda: None, lambda k: steps.append(k) or k == 3)
    finally:
        rx.close()
    assert steps == [1, 2, 3]


def test_no_command_within_the_start_timeout_is_an_error():
    rx = _Source(arrive=None)
    try:
        with pytest.raises(ValueError, match=r"twin: no command within 0.05 s"):
            run_paced(rx, 0.01, 10, 0.05, lambda: None, lambda k: pytest.fail("stepped without a command"))
    finally:
        rx.close()


@pytest.mark.parametrize("field", ["seconds", "hover_gain", "start_timeout", "release_height"])
def test_sim_vehicle_config_rejects_non_positive_values(field):
    with pytest.raises(ValueError, match=f"SimVehicleConfig.{field}"):
        SimVehicleConfig(**{field: 0.0})
