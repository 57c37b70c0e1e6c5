# The nightly regression suite (aco-bench nightly --suite nightly), sized for one CPU night on 2 cores:
# 2 encoders × 2 IL fractions × 2 seeds = 8 CILRS runs of the `quick` profile (~14 min each alone on 2 cores, pretraining
# of `aco` reused from the run directory after the first night) + the world speed benchmark.
# Bump `version` whenever anything here changes, then regenerate reports/nightly-baseline.json with
# `aco-bench nightly --update-baseline` (a baseline of another version is refused).
name: nightly
version: 2  # v2: longer world_speed measurement (v1 timed 2,000 SUMO steps, < 1 s, and swung 42 % between back-to-back runs)
description: random vs aco at 10 % and 100 % of the demonstrations, quick profile, seeds 0 and 1
task: il
profile: quick
encoders: [random, aco]
il_fractions: [0.1, 1.0]
seeds: [0, 1]
tolerance:
  success_rate: 0.10       # absolute drop of the mean (0.10 = 10 points)
  route_completion: 0.05
speed_tolerance: 0.4       # relative drop of a speed figure (shared CPUs are noisy)
confidence: 0.95
bootstrap_reps: 5000
benchmarks:
  - name: world_speed
    command: [python, benchmarks/world_speed.py, --steps, "20000", --camera-steps, "1000", --highway-steps, "300"]
    metrics: [no_camera_steps_per_s, camera_steps_per_s, highway_steps_per_s]
    timeout_s: 900
