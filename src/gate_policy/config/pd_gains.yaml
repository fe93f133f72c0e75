# Gains of the PD baseline (gate_policy.pd.PDController), the defaults of gate_policy.pd.PDGains.
# Load with PDGains.from_yaml(path), or `rosrun gate_td3 evaluate --policy pd --pd-gains FILE`.
# Missing keys keep these defaults; unknown keys or negative values are refused.
#
# The controller flies in the gate frame (x toward the gate, origin at the gate centre) and
# outputs velocity commands, clamped to the trained limits (2, 2, 1 m/s, pi/2 rad/s):
#   vx       = clip(kp_x * dist * align, v_forward_min, v_forward_max),  dist = max(-x, 0)
#   align    = 1 / (1 + (|(y, z)| / (align_m + 0.25 * dist))^2)   (slows down while off-centre)
#   vy       = -kp_y * y - kd_y * vy
#   vz       = -kp_z * z - kd_z * vz
#   yaw_rate = -kp_yaw * yaw - kd_yaw * yaw_rate
# With these values it passes the gate in 100 % of stochastic episodes from the default start
# region (tests/test_evaluate.py checks 200 of them); they are the honest baseline, not detuned.
pd_gains:
  kp_x: 0.8           # (m/s)/m: forward speed per metre of distance to the gate plane
  kp_y: 1.5           # (m/s)/m: lateral position gain
  kd_y: 0.25          # (m/s)/(m/s): lateral velocity damping
  kp_z: 1.5           # (m/s)/m: vertical position gain
  kd_z: 0.1           # (m/s)/(m/s): vertical velocity damping
  kp_yaw: 2.0         # (rad/s)/rad: yaw gain (face the gate)
  kd_yaw: 0.05        # (rad/s)/(rad/s): yaw-rate damping
  v_forward_max: 2.0  # m/s: top forward speed (at most the trained limit, 2 m/s)
  v_forward_min: 0.4  # m/s: floor of the forward speed, so the drone keeps moving through the gate
  align_m: 0.25       # m: lateral error at which forward speed is halved right at the gate
