# Pick and place (paper sec. 6, Fig. 12), flange poses in the base frame, tool pointing down.
name: pick_place
description: Approach, descend, grasp, lift, transfer, descend, release, retreat; tool down
type: cartesian
duration: 6.5
limits:
  acceleration: 30.0
  time_scaling: false
  wrist_margin_deg: 5.0
ik_seed_deg: [0, 0, 0, 0, -20, 0]
profile: smooth
waypoints:
  - {time: 0.0, position: [0.45, -0.25, -0.20], zyz_deg: [0, 180, 180]}    # start
  - {time: 1.0, position: [0.55, -0.15, -0.22], zyz_deg: [0, 180, 180]}    # approach: above pick
  - {time: 1.6, position: [0.55, -0.15, -0.36], zyz_deg: [0, 180, 180]}    # descend
  - {time: 2.1, position: [0.55, -0.15, -0.36], zyz_deg: [0, 180, 180]}    # grasp (hold)
  - {time: 2.7, position: [0.55, -0.15, -0.22], zyz_deg: [0, 180, 180]}    # lift
  - {time: 4.0, position: [0.52, 0.20, -0.22], zyz_deg: [0, 180, 150]}     # transfer, turn 30
  - {time: 4.6, position: [0.52, 0.20, -0.36], zyz_deg: [0, 180, 150]}     # descend
  - {time: 5.1, position: [0.52, 0.20, -0.36], zyz_deg: [0, 180, 150]}     # release (hold)
  - {time: 5.7, position: [0.45, 0.25, -0.20], zyz_deg: [0, 180, 150]}     # retreat
