# PD+G stability of the sampled loop over Kv x control rate, with the command acting over its
# own period (command_delay 0, lockstep) and one period late (command_delay 1, realtime-like).
# `arm-motion sweep report DIR` draws the diverged runs over the analytic bounds of the sampled
# D-action, Kv T / B_ii < 2 (delay 0) and < 1 (delay 1), for each joint's B_ii at the start pose:
# where the paper's gains stop working once the loop is sampled, which its continuous-time
# model never met. The first 2 s of the pick-and-place (smooth, from rest), so a run that
# stays stable never nears the divergence bound (10 x the 3 rad/s velocity limit). Without the
# robot's effort limits, as the paper's model and the bounds have it: at its 1000 N m an
# unstable loop at 250 Hz and faster chatters at the limit instead of diverging.
#   arm-motion sweep config/sweeps/pdg_sampling.yaml --out runs/sweeps/pdg_sampling
base: {scenario: pick_place, law: pdg, kp: 900.0, spline: clamped, duration: 2.0,
       effort_limits: false}
grid:
  command_delay: [0, 1]
  rate_hz: [100.0, 150.0, 250.0, 400.0, 600.0, 1000.0, 1500.0, 2500.0]
  kv: [10.0, 15.0, 25.0, 40.0, 60.0, 100.0, 150.0, 250.0, 400.0, 600.0]
