"""Real-time scheduling for the deployment processes (Linux SCHED_FIFO).

On a flight computer the control loop, the state receiver and the state sender run at real-time
priority so that other work cannot delay their wake-ups; ``--realtime PRIO`` on ``jugglerl deploy``
commands calls :func:`set_realtime`. It needs root, CAP_SYS_NICE or an ``rtprio`` limit; the
processes sleep almost all the time, so they take little CPU from the rest of the machine (the
kernel also caps real-time tasks at ``sched_rt_runtime_us``, 95 % by default).
"""

from __future__ import annotations

import os


def set_realtime(priority: int) -> None:
    """Put the calling process under SCHED_FIFO at ``priority`` (1..99); 0 does nothing."""
    if priority == 0:
        return
    if not 1 <= priority <= 99:
        raise ValueError(f"realtime priority must be 0 (off) or in 1..99 (got {priority})")
    if not hasattr(os, "sched_setscheduler"):
        raise ValueError("realtime scheduling needs Linux (os.sched_setscheduler)")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise ValueError(f"SCHED_FIFO priority {priority} not permitted: run as root, grant CAP_SYS_NICE, "
                         "or raise the rtprio limit (ulimit -r)") from None


def scheduler_name() -> str:
    """The calling process's scheduling policy, for benchmark records."""
    if not hasattr(os, "sched_getscheduler"):
        return "unknown"
    pol = os.sched_getscheduler(0)
    if pol == os.SCHED_FIFO:
        return f"SCHED_FIFO {os.sched_getparam(0).sched_priority}"
    return "SCHED_OTHER" if pol == os.SCHED_OTHER else str(pol)
