# State of the bicycle: estimated (/bike/state) or true (/sim/ground_truth).
# Frames: positions and heading in "map" (ENU, origin at the track datum, REP-103);
# angles and rates of the frame "base_link" (rear-wheel contact point, x forward, z up).
# header.stamp is the time the state refers to: the stamp of the newest measurement fused
# (estimator) or the plant time of the sample (ground truth). header.frame_id is "map".
std_msgs/Header header

float64 x            # [m] rear contact point, map x (east)
float64 y            # [m] rear contact point, map y (north)
float64 psi          # [rad] heading about map z, 0 = along +x, counter-clockwise positive
float64 v            # [m/s] forward speed of the rear contact point
float64 v_dot        # [m/s^2] forward acceleration
float64 phi          # [rad] lean angle, paper sign: positive = lean left, into a left turn (delta > 0); base_link is map-rolled by -phi (bike_model.plant)
float64 phi_dot      # [rad/s] lean rate
float64 delta        # [rad] steering angle about the (upward) steering axis, positive = steer left
float64 delta_dot    # [rad/s] steering rate

# Row-major 8x8 covariance of [x, y, psi, v, phi, phi_dot, delta, delta_dot] in the units above.
# All zeros when unknown (ground truth).
float64[64] covariance

bool valid           # false while the estimator is not initialised (fields then carry no information)
bool fallen          # true once |phi| passed the fall angle (plant) or the estimate says so
