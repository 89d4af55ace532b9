"""Previous implementations kept as test oracles (not library code).

The lockstep twin used to run one deployment ``Runtime``, ``StateEstimator`` and latency channel per
trial (``lockstep_v1``, ``sensing_v1``: the per-trial path, each trial what ``deploy run`` does for one
vehicle) with one-vehicle filters (``drone_filter_v1``, ``ball_tracker_v1``). The batched
implementation in ``jugglerl`` is checked against them: the filter banks row by row (exactly), the
lockstep statistics within noise.
"""
