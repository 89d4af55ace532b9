"""Stand-ins for a state source and a command sink, for runtime tests that feed datagrams by hand."""

from __future__ import annotations

from jugglerl.deploy.lcp import MSG_STATE, NewestFilter


class FakeSource:
    """Stands in for LcpUdpReceiver: offer() datagrams by hand (one clock: the arrival time ``rx_ns`` is also
    the receiver's wall-clock time unless ``wall_ns`` is given)."""

    def __init__(self) -> None:
        self.filter = NewestFilter(MSG_STATE)

    @property
    def latest(self):
        return self.filter.latest

    def offer(self, data: bytes, rx_ns: int | None = None, wall_ns: int | None = None) -> None:
        self.filter.offer(data, rx_ns, rx_ns if wall_ns is None else wall_ns)

    def drain(self) -> int:
        return 0

    def fileno(self) -> int:  # pragma: no cover - cycle() tests never select
        raise OSError

    def close(self) -> None:
        pass


class ListSink:
    """A command sink that keeps what was sent."""

    def __init__(self) -> None:
        self.sent = []

    def send(self, cmd) -> None:
        self.sent.append(cmd)

    def close(self) -> None:
        pass
