"""Hits, apexes, successful hits and wrong hits, from the simulator's contact events.

Rules (documented in docs/task.md):

* contact: any ball-racket impact in the control step (first one used for height/radius).
* hit (the paper's Eq. 4a; the metric counts these): a contact inside ``contact_window`` (world z of
  the contact point) with the ball armed (it passed an apex since the previous contact, if
  ``require_apex_between_hits``; an unarmed contact is a wrong hit).
* rewarded hit (pays r_hit and r_contact): a hit that also passes the training-side anti-dribble
  gates: the ball falls at least ``incoming_speed_gate`` m/s and it is at least
  ``min_steps_between_hits`` steps after the previous rewarded hit. These gates shape the reward only;
  they never remove a hit from the metric.
* apex: the ball's v_z turns from + to - during a step without contact. Apex height is
  z_prev + v_z,prev^2 / (2 g) (the drag-free apex of the ballistic arc, exact to ~1 mm here).
* successful hit (Eq. 4a and 4b; pays r_apex; the paper's metric): the first apex after a hit lies in
  ``apex_window``.
* wrong hit: a contact while the ball is not armed (hit again before it passed an apex).
* miss: an armed ball whose centre falls through the racket plane (the height of the racket centre,
  CoG + ``racket.offset``) during a step without contact; ``miss_distance`` is its horizontal distance
  from the racket centre after the step (pays r_near_miss; needs the drone's positions).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from jugglerl.physics.state import ContactEvents
from jugglerl.task.config import TaskConfig


@dataclass
class HitTracker:
    """Per-env memory of the hit logic. All (N,)."""

    armed: torch.Tensor
    """bool: the ball passed an apex since the last contact (the next contact may count)."""
    pending: torch.Tensor
    """bool: a counted hit is waiting for its apex."""
    steps_since_hit: torch.Tensor
    """int64: control steps since the last rewarded hit (large at reset)."""

    @staticmethod
    def initial(n: int, device: torch.device) -> HitTracker:
        return HitTracker(
            armed=torch.ones(n, dtype=torch.bool, device=device),
            pending=torch.zeros(n, dtype=torch.bool, device=device),
            steps_since_hit=torch.full((n,), 10_000, dtype=torch.long, device=device),
        )

    def where(self, mask: torch.Tensor, other: HitTracker) -> HitTracker:
        return HitTracker(
            armed=torch.where(mask, other.armed, self.armed),
            pending=torch.where(mask, other.pending, self.pending),
            steps_since_hit=torch.where(mask, other.steps_since_hit, self.steps_since_hit),
        )


@dataclass
class StepEvents:
    """What happened in one control step. All (N,)."""

    contact: torch.Tensor
    """bool: a ball-racket impact happened."""
    hit: torch.Tensor
    """bool: the impact is a hit by Eq. 4a (armed, contact inside the contact window)."""
    rewarded_hit: torch.Tensor
    """bool: a hit that also passes the anti-dribble reward gates (pays r_hit, r_contact)."""
    wrong_hit: torch.Tensor
    """bool: impact before the ball passed an apex since the previous one."""
    apex: torch.Tensor
    """bool: the ball passed its apex."""
    apex_z: torch.Tensor
    """float: apex height where ``apex`` (else 0), m."""
    success: torch.Tensor
    """bool: the apex following a hit lay in the apex window."""
    scored_apex: torch.Tensor
    """bool: an apex that follows a counted hit (successful or not)."""
    contact_radius: torch.Tensor
    """float: distance of the contact point from the racket centre where ``contact``, m."""
    contact_z: torch.Tensor
    """float: world height of the contact point where ``contact``, m."""
    predicted_apex_z: torch.Tensor
    """float: where ``hit``, the apex the ball's state after the step predicts (drag-free), m; else 0."""
    miss: torch.Tensor
    """bool: an armed ball fell through the racket plane without a contact."""
    miss_distance: torch.Tensor
    """float: where ``miss``, the ball's horizontal distance from the racket centre, m; else 0."""


def update_events(
    tracker: HitTracker,
    contacts: ContactEvents,
    prev_ball_pos: torch.Tensor,
    prev_ball_vel: torch.Tensor,
    ball_vel: torch.Tensor,
    cfg: TaskConfig,
    ball_pos: torch.Tensor | None = None,
    prev_quad_pos: torch.Tensor | None = None,
    quad_pos: torch.Tensor | None = None,
) -> tuple[HitTracker, StepEvents]:
    """Advance the hit logic by one control step.

    prev_ball_pos, prev_ball_vel: (N, 3) ball state before the step; ball_vel, ball_pos: (N, 3) after it
    (``ball_pos`` only feeds ``predicted_apex_z``; without it that is 0); prev_quad_pos, quad_pos: (N, 3)
    drone positions before / after the step (they feed ``miss``; without them (and ``ball_pos``) no
    step is a miss).
    """
    contact = contacts.any
    radius, _, _, world = contacts.first()
    contact_z = world[:, 2]
    lo, hi = cfg.contact_window
    in_window = (contact_z >= lo) & (contact_z <= hi)
    fast_enough = -prev_ball_vel[:, 2] >= cfg.incoming_speed_gate
    gap_ok = tracker.steps_since_hit >= cfg.min_steps_between_hits
    armed_ok = tracker.armed if cfg.require_apex_between_hits else torch.ones_like(contact)
    hit = contact & armed_ok & in_window
    rewarded_hit = hit & fast_enough & gap_ok
    wrong_hit = contact & ~tracker.armed

    g = cfg.sim.quad.gravity
    apex = (prev_ball_vel[:, 2] > 0) & (ball_vel[:, 2] <= 0) & ~contact
    apex_z = torch.where(apex, prev_ball_pos[:, 2] + prev_ball_vel[:, 2] ** 2 / (2.0 * g), 0.0)
    alo, ahi = cfg.apex_window
    scored_apex = apex & tracker.pending
    success = scored_apex & (apex_z >= alo) & (apex_z <= ahi)

    if ball_pos is None:
        predicted = torch.zeros_like(apex_z)
    else:
        predicted = torch.where(hit, ball_pos[:, 2] + ball_vel[:, 2].clamp_min(0.0) ** 2 / (2.0 * g), 0.0)
    if ball_pos is None or prev_quad_pos is None or quad_pos is None:
        miss = torch.zeros_like(contact)
        miss_distance = torch.zeros_like(apex_z)
    else:
        off = cfg.sim.racket.offset
        miss = tracker.armed & ~contact & (prev_ball_pos[:, 2] > prev_quad_pos[:, 2] + off) \
            & (ball_pos[:, 2] <= quad_pos[:, 2] + off)
        d = torch.linalg.vector_norm(ball_pos[:, :2] - quad_pos[:, :2], dim=-1)
        miss_distance = torch.where(miss, d, 0.0)
    pending = (tracker.pending & ~apex) | hit
    armed = (tracker.armed | apex) & ~contact
    steps = torch.where(rewarded_hit, torch.zeros_like(tracker.steps_since_hit), tracker.steps_since_hit + 1)
    new_tracker = HitTracker(armed=armed, pending=pending, steps_since_hit=steps)
    events = StepEvents(
        contact=contact, hit=hit, rewarded_hit=rewarded_hit, wrong_hit=wrong_hit, apex=apex, apex_z=apex_z,
        success=success,
        scored_apex=scored_apex, contact_radius=radius, contact_z=contact_z,
        predicted_apex_z=predicted, miss=miss, miss_distance=miss_distance,
    )
    return new_tracker, events
