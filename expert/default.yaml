# The noisy PID expert (aco_bench/expert). Gains are dimensionless unless a unit is given.
lateral:
  kp: 1.0              # on the pure-pursuit wheel angle to the look-ahead point (1 = pure pursuit)
  ki: 0.05             # per unit error * s
  kd: 0.02             # per unit error / s
  lookahead_base_m: 2.0
  lookahead_per_mps: 0.45   # [s] look-ahead grows with speed
  lookahead_max_m: 10.0
longitudinal:
  kp: 0.35             # throttle per m/s of speed error
  ki: 0.03
  kd: 0.02
  max_throttle: 0.8
  coast_band: 0.3      # [m/s] over-speed that is coasted rather than braked
  standstill_brake: 0.0  # brake held once stopped. 0: the ego cannot roll (no slopes), so a held
                         # brake carries no information, and it taught CILRS "speed 0 => brake":
                         # the policy never started (docs/BENCHMARKS.md, validity)
speeds:
  cruise_mps: 7.0      # [m/s] target on straight roads, capped by the speed limit
  limit_factor: 0.95   # fraction of the lane's speed limit never exceeded
  turn_mps: 4.0        # [m/s] through turns at junctions and sharp bends
  comfort_decel: 3.0   # [m/s^2] planned deceleration to stop lines, leaders, pedestrians
gaps:
  stop_line_m: 1.0     # [m] front bumper to stop line when waiting at red
  min_gap_m: 4.0       # [m] standing gap to a leader
  headway_s: 1.2       # [s] time gap to a leader while moving
  pedestrian_m: 4.0    # [m] stop this far before a pedestrian or a crossing car predicted on the path
noise:                 # CARLA data collector: independent per episode
  lateral_probability: 0.2
  longitudinal_probability: 0.2
  spike_min_s: 0.5     # [s] shortest lateral spike (ramp away and back)
  spike_max_s: 2.5     # [s] longest
  spike_steer: 0.35    # peak steer offset at standstill, scaled down with speed
  spike_speed_scale_mps: 8.0  # [m/s] peak offset = spike_steer / (1 + speed / this)
  spike_gap_min_s: 2.0 # [s] quiet time between spikes
  spike_gap_max_s: 6.0
  longitudinal_throttle: 0.5  # throttle / brake perturbation amplitude
