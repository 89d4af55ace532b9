"""The twin in real time: the same plant and sensors as the lockstep runs, behind a real transport.

``jugglerl deploy twin --twin PRESET|FILE`` runs :class:`RealtimeTwin`: one trial of the twin world
(:class:`twin.plant.Plant`, the racket/airframe/battery effects) stepped every 5 ms sub-step on the
monotonic clock with the newest LCP command (flown by ``twin.plant.flight_controller_command``), the
sensors and deployment estimators of :class:`twin.sensing.SensorSuite` producing the state, sent at
200 Hz over LCP/UDP (or the baseline JSON/TCP) to ``jugglerl deploy run``. Commands arrive from any
command source of ``deploy.endpoints``: LCP COMMAND datagrams or, with ``mavlink://``, MAVLink
SET_ATTITUDE_TARGET (``deploy.mavlink_source``: the twin acting as the flight controller). The
transport latency is the real one of the loopback socket, so ``TransportEffects`` is not used here.
The pacing is ``deploy.twin.run_paced``, the loop of the plain simulated vehicle too: before the first
command the world is frozen (ball held, drone hovering) while the filters initialise on the static
scene; the trial then runs until failure, an empty battery, the trial cap or ``seconds``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from jugglerl.deploy.endpoints import open_command_source, open_state_sink
from jugglerl.deploy.lcp import CommandMsg
from jugglerl.deploy.security import LinkSecurity
from jugglerl.deploy.twin import run_paced
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import TwinConfig
from jugglerl.twin.plant import Plant, flight_controller_command
from jugglerl.twin.sensing import SensorSuite


@dataclass(frozen=True)
class RealtimeConfig:
    """One real-time trial."""

    seconds: float = 20.0
    """Longest run after the first command, s (the twin's trial limit also applies)."""
    release_height: float | None = None
    """Ball release height, m (None: the task's randomised release)."""
    seed: int = 0
    """Seed of the initial state, sensors and airframe."""
    start_timeout: float = 30.0
    """Give up if no command arrives within this many seconds."""
    time_scale: float = 1.0
    """Simulated seconds per wall-clock second (1: real time). Below 1 (slow motion, for a machine that
    cannot step the twin in real time) run ``deploy run`` with ``--control-hz 50 * scale`` and
    ``--stale-ms 50 / scale`` so it sees the same simulated timing."""

    def __post_init__(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"RealtimeConfig.seconds must be > 0 (got {self.seconds})")
        if not 0 < self.time_scale <= 1:
            raise ValueError(f"RealtimeConfig.time_scale must be in (0, 1] (got {self.time_scale})")


_VEHICLE0 = np.zeros(1, dtype=np.int64)


class RealtimeTwin:
    """Binds ``command_url`` (a command source: ``lcp://``, or ``mavlink://``: SET_ATTITUDE_TARGET, the twin as
    the flight controller), sends estimated state to ``state_url`` (``lcp://`` or ``json+tcp://``), under
    ``security``."""

    def __init__(self, twin: TwinConfig, cfg: RealtimeConfig, state_url: str, command_url: str,
                 security: LinkSecurity | None = None) -> None:
        self.twin, self.cfg = twin, cfg
        task = TaskConfig.preset(twin.task_preset)
        if cfg.release_height is not None:
            task = replace(task, release_height=cfg.release_height, dr=replace(task.dr, ball_z=()))
        self.task = task
        self.plant = Plant(twin, task, 1, cfg.seed, cfg.seed)
        self.dt = self.plant.dt
        self.sensors = SensorSuite(twin.sensing, 1, [cfg.seed], self.dt, task.sim.quad.gravity, t_start=0.0)
        self.rx = open_command_source(command_url, security)
        try:
            self.tx = open_state_sink(state_url, security, timeout=cfg.start_timeout)
        except Exception:
            self.rx.close()
            raise
        self.late_steps = 0
        self.apex_z: list[float] = []
        self._t_sense = 0.0
        """Sensor clock, s (the physics clock ``plant.t`` starts at the first command)."""

    def _publish(self, prev, state) -> None:
        """Sense the sub-step from ``prev`` to ``state``, send the estimate once the estimators are ready."""
        pub = self.sensors.step(self._t_sense, prev, state, _VEHICLE0)
        self._t_sense += self.dt
        if pub.vehicles.size:  # the estimators are ready
            self.tx.send(pub.msg(0))

    def _command(self) -> torch.Tensor:
        cmd: CommandMsg = self.rx.latest.msg
        q = self.plant.state.quat[0].double().numpy()
        return torch.tensor([flight_controller_command(cmd, q, self.twin.hover_gain, self.task.rate_max)])

    def _step(self, k: int) -> bool:
        """Sub-step ``k`` with the newest command; True when the trial ended."""
        p = self.plant
        prev = p.state
        ended = bool(p.step(self._command())[0])
        ev = p.last_events
        if bool(ev.scored_apex[0]):
            self.apex_z.append(float(ev.apex_z[0]))
        if ended:
            return True
        self._publish(prev, p.state)
        return False

    def run(self) -> dict:
        """Run one trial (see module docstring); returns its counts and why it ended."""
        p = self.plant
        paced = run_paced(self.rx, self.dt / self.cfg.time_scale, int(round(self.cfg.seconds / self.dt)),
                          self.cfg.start_timeout, lambda: self._publish(p.state, p.state), self._step)
        self.late_steps = paced.late_steps
        end = p.end[0] or "time_out"
        return {"successful_hits": int(p.successful_hits[0]), "hits": int(p.hits[0]), "contacts": int(p.contacts[0]),
                "seconds": p.t, "end": end, "late_steps": self.late_steps,
                "mean_apex_m": float(np.mean(self.apex_z)) if self.apex_z else float("nan"),
                "commands_rejected": self.rx.filter.rejected_total}

    def close(self) -> None:
        self.tx.close()
        self.rx.close()
