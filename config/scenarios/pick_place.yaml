# Pick and place (paper sec. 6, Fig. 12): flange poses in the base frame, tool pointing down
# (flange z = -z of the base: zyz [0, 180, 180] deg = Rx(180 deg)), a few seconds long.
#
# Where: the pick at [0.55, -0.15, -0.36] m and the place at [0.52, 0.20, -0.36] m lie in front
# of and below the base, where this arm works (at q = 0 the flange is at [0.39, 0, -0.262] m).
# Reaching out past x = 0.39 m tilts the forearm, which keeps q5 clear of the wrist singularity
# (q5 = 0 is a vertical forearm under a downward tool): along the whole planned trajectory
# q5 stays in [-34.9, -19.5] deg, and the wrist-centre Jacobian's smallest singular value stays
# >= 0.089 m/rad (no elbow or shoulder singularity); the transfer turns the tool 30 deg about
# its axis (slerp) to place the part rotated.
# profile smooth: the flange comes to rest at every waypoint (grasp and release are holds, and
#   the path has corners), so with 20 points per segment the peak joint acceleration is
#   19.9 rad/s^2 and the peak velocity 1.85 rad/s (limit 3); the paper's constant-speed
#   division (profile linear) needs 123 rad/s^2 at the corners: slow it or give it time.
# The arm starts at the IK of the first pose from ik_seed (q5 negative: the branch the whole
#   path is on): about [-29.1, 5.9, 13.6, 0, -19.5, -29.1] deg.
name: pick_place
description: Approach, descend, grasp, lift, transfer, descend, release, retreat; tool down
type: cartesian
duration: 6.5                      # s: the motion ends at 5.7 s, then 0.8 s to settle
profile: smooth
limits:
  acceleration: 30.0               # rad/s^2, every joint
  time_scaling: false              # the timing below fits; a violation is an error
  wrist_margin_deg: 5.0
ik_seed_deg: [0, 0, 0, 0, -20, 0]
waypoints:
  - {time: 0.0, position: [0.45, -0.25, -0.20], zyz_deg: [0, 180, 180]}    # start
  - {time: 1.0, position: [0.55, -0.15, -0.22], zyz_deg: [0, 180, 180]}    # approach: above pick
  - {time: 1.6, position: [0.55, -0.15, -0.36], zyz_deg: [0, 180, 180]}    # descend
  - {time: 2.1, position: [0.55, -0.15, -0.36], zyz_deg: [0, 180, 180]}    # grasp (hold)
  - {time: 2.7, position: [0.55, -0.15, -0.22], zyz_deg: [0, 180, 180]}    # lift
  - {time: 4.0, position: [0.52, 0.20, -0.22], zyz_deg: [0, 180, 150]}     # transfer, turn 30 deg
  - {time: 4.6, position: [0.52, 0.20, -0.36], zyz_deg: [0, 180, 150]}     # descend
  - {time: 5.1, position: [0.52, 0.20, -0.36], zyz_deg: [0, 180, 150]}     # release (hold)
  - {time: 5.7, position: [0.45, 0.25, -0.20], zyz_deg: [0, 180, 150]}     # retreat
