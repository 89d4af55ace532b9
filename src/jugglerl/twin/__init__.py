"""The sim-to-real twin (docs/twin.md).

* ``config``: ``TwinConfig`` (racket, vehicle, battery, sensing, transport effects), presets, YAML.
* ``plant``: the batched twin world stepped per 5 ms sub-step (physics + effects + the task's events
  and termination rules) and the flight-controller model.
* ``sensing``: mocap/IMU sensors feeding the deployment estimators, and the state transport channel.
* ``lockstep``: N trials in simulated time through ``deploy.runtime.Runtime``.
* ``realtime``: one trial paced on the clock behind a real socket (``jugglerl deploy twin --twin``), by
  the real-time loop of ``deploy.twin`` and any command source of ``deploy.endpoints`` (LCP, MAVLink).
* ``experiments`` / ``plots``: the paper's real-world experiments (``jugglerl experiment NAME``).
"""
