"""State estimators shared by the model-based baseline and the deployment runtime."""

from jugglerl.estimation.ball_filter import BallFilterConfig, BallKalmanFilter

__all__ = ["BallFilterConfig", "BallKalmanFilter"]
