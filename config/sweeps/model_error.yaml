# CTC against PD+G on the pick-and-place when the controller's model is wrong: every link's mass
# and inertia tensor scaled by mass_scale (-30 % .. +30 %), and a payload at the flange that the
# controller is not told of (payload_known: false), 0 .. 2 kg. 32 Sobol points for each law.
#   arm-motion sweep config/sweeps/model_error.yaml --out runs/sweeps/model_error
base: {scenario: pick_place, spline: clamped, rate_hz: 1000.0, payload_known: false}
grid:
  law: [ctc, pdg]
sample: {method: sobol, n: 32, seed: 1, ranges: {mass_scale: [0.7, 1.3], payload_kg: [0.0, 2.0]}}
