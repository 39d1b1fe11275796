"""Path-tracking MPC of the riderless bicycle (Persson et al., Sec. IV-B). No rclpy import."""
