# The paper's step test (sec. 6, Figs. 8-11): rest to rest from the home pose q = 0, the joint-space
# target held from t = 0 so the controller sees a pure step (one trajectory point at t = 0).
#
# Target [30, -45, 60, 20, 45, -30] deg (the issue's suggestion, checked):
# - inside every joint's limits [-174.75, 174.75] deg with > 110 deg to spare;
# - q5 = 45 deg: half-way between the wrist singularities q5 = 0 and q5 = 180 deg;
# - q3 = 60 deg: 30 deg short of the elbow singularity (arm stretched at q3 = +90 deg, folded at
#   -90 deg); the wrist-centre Jacobian's smallest singular value there is 0.089 m/rad (0.24 at
#   home), the full 6x6 Jacobian's 0.080, so the target is well conditioned;
# - every joint moves (the step excites all six, as in the paper's figures), and the flange ends
#   at [0.393, 0.204, -0.484] m, in front of and below the base like the rest of the workspace.
# Home (q = 0) lies on the wrist singularity, which does not matter here: the step is joint space.
name: step
description: Paper's step test, home to a joint target held from t = 0
type: step
duration: 2.0                                # s: CTC with wn = 30 rad/s settles in ~0.2 s
initial_positions_deg: [0, 0, 0, 0, 0, 0]
target_deg: [30, -45, 60, 20, 45, -30]
