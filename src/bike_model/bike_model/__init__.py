"""Pure-Python model library for the riderless bicycle (Persson et al.).

No module in this package imports rclpy. See ``docs/bike_model_api.md`` for the contract.
"""

__all__ = ["__version__"]
__version__ = "0.1.0"
