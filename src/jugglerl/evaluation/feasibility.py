"""Which restitutions can be juggled at all: the racket-speed bound of a steady juggle.

A steady (period-1) juggle returns the ball to the same apex every cycle, so each hit must give back
the speed the ball brought in. With the racket moving up at u when it meets a ball falling at v_in,
the ball leaves at v_out = (G - 1) v_in + G u, where G = 1 + e for a drop-test restitution e (the
simulator's default meaning, drone recoil included; docs/physics.md). The racket must therefore be
moving up at u = (v_out - (G - 1) v_in) / G, and the less bouncy the racket, the faster.

The drone's vertical speed is bounded by what it can do in one cycle: between two hits (flight time
T) its vertical acceleration lies in [-g, a_max - g] (collective thrust in [0, a_max], the task's
``thrust_max_acc``; level flight, which tilting only makes worse), and it must come back to the same
height and the same upward speed u. The largest such u is reached by bang-bang thrust (none, then
full) and is u_max = T g (a_max - g) / (2 a_max) (:func:`max_racket_speed`). Without drag
(v_out = v_in = g T / 2) the two give a closed form that depends on nothing but the thrust cap:

    e >= g / (2 a_max - g)            (0.486 for the task's a_max = 15 m/s^2)

for every pair of contact and apex heights. Ball drag (the ball loses speed on the way up and down)
raises the bound a little; :func:`restitution_floor` evaluates it with the simulator's drag on a
grid over the task's contact and apex windows and keeps the most favourable pair. The bound is
optimistic for the drone (no rotor lag, no attitude work, perfect timing, a centred contact), so
below it no controller can keep the ball's apex inside the window cycle after cycle; above it
juggling is possible, not guaranteed. It says nothing about aperiodic recoveries (a single hard hit
after a low apex), only about sustained juggling.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import torch

from jugglerl.baseline.impact import vertical_apex
from jugglerl.physics.racket import restitution_factor

if TYPE_CHECKING:
    from jugglerl.task.config import TaskConfig


def max_racket_speed(cycle_time: float | torch.Tensor, thrust_max_acc: float, gravity: float
                     ) -> float | torch.Tensor:
    """Highest upward racket speed at a hit that the drone can repeat every ``cycle_time`` s, m/s.

    Vertical acceleration in [-g, a_max - g], back to the same height and speed after each cycle:
    u_max = T g (a_max - g) / (2 a_max) (0 when a_max <= g: the drone cannot climb).
    """
    if not (math.isfinite(thrust_max_acc) and thrust_max_acc > 0.0 and gravity > 0.0):
        raise ValueError(f"thrust_max_acc and gravity must be finite and > 0 (got {thrust_max_acc}, {gravity})")
    climb = max(thrust_max_acc - gravity, 0.0)
    return cycle_time * gravity * climb / (2.0 * thrust_max_acc)


def drag_free_floor(thrust_max_acc: float, gravity: float) -> float:
    """The drag-free bound e >= g / (2 a_max - g) (drop-test meaning); 1 when the drone cannot climb."""
    if thrust_max_acc <= gravity:
        return 1.0
    return gravity / (2.0 * thrust_max_acc - gravity)


@dataclass(frozen=True)
class RestitutionFloor:
    """Lowest restitution of a steady juggle in a task (see the module docstring)."""

    e_min: float
    """Lowest sweet-spot restitution (in the racket's ``restitution_meaning``) for which some contact and
    apex height inside the windows allow a steady juggle, ball drag included."""
    e_min_drag_free: float
    """The same without drag: g / (2 a_max - g) in the drop-test meaning."""
    contact_z: float
    """Contact height of the most favourable pair, m."""
    apex_z: float
    """Apex height of the most favourable pair, m."""
    racket_speed: float
    """Upward racket speed needed there at e_min (= the most the thrust cap allows), m/s."""
    thrust_max_acc: float
    """The thrust cap a_max used, m/s^2."""

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def _impulse_gain(e: torch.Tensor | float, task: TaskConfig, ball_mass: float) -> torch.Tensor | float:
    """G with v_out = (G - 1) v_in + G u at a centred contact.

    The ball's speed change is the normal impulse over its mass, j / m_ball = restitution_factor * u_n /
    (m_ball k_n) (``physics.racket``), with u_n = v_in + u and, at the centre (no lever arm),
    k_n = 1 / m_ball + 1 / m_drone (1 / m_ball when the drone ignores impacts)."""
    sim = task.sim
    inv_mb = 1.0 / ball_mass
    k_n = inv_mb + (1.0 / sim.quad.mass if sim.ball_reaction else 0.0)
    return restitution_factor(e, k_n, inv_mb, sim) / (ball_mass * k_n)


def _restitution_of_gain(gain: torch.Tensor, task: TaskConfig, ball_mass: float) -> torch.Tensor:
    """The inverse of :func:`_impulse_gain`: the restitution that gives impulse gain ``gain``."""
    sim = task.sim
    if sim.ball_reaction and sim.racket.restitution_meaning != "drop_test":
        return gain * (sim.quad.mass + ball_mass) / sim.quad.mass - 1.0
    return gain - 1.0


def _window_grid(task: TaskConfig, ball_mass: float | None, grid: int
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, float]:
    """(contact z (grid, 1), apex z (1, grid), v_out, v_in, u_max (grid, grid)) of steady cycles, and the
    ball mass used."""
    if grid < 2:
        raise ValueError(f"grid must be >= 2 (got {grid})")
    sim = task.sim
    g, a_max = sim.quad.gravity, task.thrust_max_acc
    mass = sim.ball.mass if ball_mass is None else ball_mass
    if not (math.isfinite(mass) and mass > 0.0):
        raise ValueError(f"ball_mass must be finite and > 0 (got {mass})")
    from jugglerl.params import drag_k

    k = drag_k(mass, sim.ball.radius, sim.ball.drag_coefficient, sim.ball.air_density) if sim.ball_drag else 0.0
    k = max(k, 1e-9)  # the closed forms' drag-free limit (vertical_apex does the same)
    c, vt = math.sqrt(g * k), math.sqrt(g / k)
    dt = torch.float64
    zc = torch.linspace(*task.contact_window, grid, dtype=dt).unsqueeze(1)
    za = torch.linspace(*task.apex_window, grid, dtype=dt).unsqueeze(0)
    h = za - zc  # (grid, grid) apex gain over the contact, > 0 (the windows do not overlap)
    v_out = vt * torch.sqrt(torch.expm1(2.0 * k * h))  # launch speed for that apex gain, with drag
    t_up, _ = vertical_apex(zc.expand_as(h), v_out, k, g)
    s_down = torch.acosh(torch.exp(k * h)) / c  # fall time from the apex back to the contact height
    v_in = vt * torch.tanh(c * s_down)
    u_max = max_racket_speed(t_up + s_down, a_max, g)
    return zc, za, v_out, v_in, u_max, mass


def restitution_floor(task: TaskConfig, ball_mass: float | None = None, grid: int = 41) -> RestitutionFloor:
    """The lowest restitution for which a steady juggle inside ``task``'s windows is possible.

    ``ball_mass`` (kg) sets the drag (default: the task's nominal ball); ``grid`` points per window.
    """
    zc, za, v_out, v_in, u_max, mass = _window_grid(task, ball_mass, grid)
    gain = (v_out + v_in) / (v_in + u_max)  # the smallest G with (G - 1) v_in + G u_max >= v_out
    e = _restitution_of_gain(gain, task, mass)
    flat = int(torch.argmin(e))
    i, j = divmod(flat, grid)
    e_min = float(e[i, j])
    g_min = _impulse_gain(e_min, task, mass)
    need = float((v_out[i, j] - (g_min - 1.0) * v_in[i, j]) / g_min)
    a_max = task.thrust_max_acc
    return RestitutionFloor(e_min=e_min, e_min_drag_free=drag_free_floor(a_max, task.sim.quad.gravity),
                            contact_z=float(zc[i, 0]), apex_z=float(za[0, j]), racket_speed=need, thrust_max_acc=a_max)


def racket_speed_share(task: TaskConfig, restitution: float, ball_mass: float | None = None, grid: int = 41) -> float:
    """Upward racket speed a steady juggle at ``restitution`` needs, as a share of the most the thrust cap
    allows (the most favourable contact and apex heights in the windows); > 1 means impossible."""
    if not (math.isfinite(restitution) and 0.0 <= restitution <= 1.0):
        raise ValueError(f"restitution must lie in [0, 1] (got {restitution})")
    _, _, v_out, v_in, u_max, mass = _window_grid(task, ball_mass, grid)
    gain = _impulse_gain(restitution, task, mass)
    need = (v_out - (gain - 1.0) * v_in) / gain
    return float((need / u_max.clamp_min(1e-12)).min())
