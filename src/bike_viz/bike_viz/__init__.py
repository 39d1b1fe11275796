"""bike_viz: the bike as ROS tools see it (TF, odometry, robot description, markers)."""
