# A minutes-long nightly suite for trying the machinery (and what the tests run): smoke profile,
# one encoder, two IL fractions, one seed, no benchmark commands (speeds come from the runs' timings).
name: smoke
version: 1
description: random at 50 % and 100 %, smoke profile, seed 0
task: il
profile: smoke
encoders: [random]
il_fractions: [0.5, 1.0]
seeds: [0]
tolerance:
  success_rate: 0.10
  route_completion: 0.05
speed_tolerance: 0.6
