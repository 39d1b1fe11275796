"""bike_estimation: extended Kalman filter (filterpy) state estimation for the riderless bicycle.

Pure Python, no rclpy.  Main entry point: :class:`bike_estimation.ekf.BikeEstimator`.
"""

from .config import ConfigError, EstimatorConfig, load_config
from .ekf import BikeEstimator, Estimate, SensorStats

__all__ = [
    "BikeEstimator", "Estimate", "SensorStats", "EstimatorConfig", "ConfigError", "load_config",
]
