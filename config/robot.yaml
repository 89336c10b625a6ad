# The paper's arm (Table 1): three links and a spherical wrist, standard DH, SI units, radians.
# T(i-1, i) = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha).  link.com: m in DH frame i;
# link.inertia: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] kg m^2 about the com, frame-i axes.
# motor i sits on link i-1 at the origin of frame i-1; its rotor spins at gear_ratio * qd_i.
# The paper gives no inertial data: these values are the project's, fixed so results compare.
# Friction zero: the paper's step test.
# limits.position: the end stops (the plant stops a joint there, inelastically); velocity: what
# the planner keeps to, and 10x it is the simulator's divergence bound. limits.effort: the paper
# gives none; 1000 N m on every joint is above the most any of its tests asks (942 N m: PD+G's
# Kp = 900 N m/rad times the 60 deg step of joint3, at the step's first period), so no result of
# `make demo` is clipped, while a command beyond it (a typo, 1e300) is clipped and said.
name: paper_arm
gravity: [0.0, 0.0, -9.81]          # m/s^2, base frame
joints:
  - name: joint1
    dh: {a: 0.0, alpha: 1.5707963267948966, d: 0.201, offset: 0.0}   # alpha = 90 deg
    link: {mass: 4.0, com: [0.0, -0.1, 0.0], inertia: [0.02, 0.01, 0.02, 0.0, 0.0, 0.0]}
    motor: {mass: 0.0, rotor_inertia: 2.0e-5, gear_ratio: 100.0}
    friction: {viscous: 0.0, coulomb: 0.0}
    limits: {position: [-3.05, 3.05], velocity: 3.0, effort: 1000.0}
  - name: joint2
    dh: {a: 0.39, alpha: 0.0, d: 0.065, offset: 0.0}   # alpha = 0 deg
    link: {mass: 3.5, com: [-0.195, 0.0, 0.0], inertia: [0.005, 0.045, 0.045, 0.0, 0.0, 0.0]}
    motor: {mass: 1.2, rotor_inertia: 2.0e-5, gear_ratio: 100.0}
    friction: {viscous: 0.0, coulomb: 0.0}
    limits: {position: [-3.05, 3.05], velocity: 3.0, effort: 1000.0}
  - name: joint3
    dh: {a: 0.0, alpha: 1.5707963267948966, d: -0.065, offset: 0.0}   # alpha = 90 deg
    link: {mass: 2.5, com: [0.0, 0.0, 0.15], inertia: [0.03, 0.03, 0.004, 0.0, 0.0, 0.0]}
    motor: {mass: 1.0, rotor_inertia: 1.5e-5, gear_ratio: 100.0}
    friction: {viscous: 0.0, coulomb: 0.0}
    limits: {position: [-3.05, 3.05], velocity: 3.0, effort: 1000.0}
  - name: joint4
    dh: {a: 0.0, alpha: -1.5707963267948966, d: 0.38, offset: 0.0}   # alpha = -90 deg
    link: {mass: 0.4, com: [0.0, 0.0, 0.0], inertia: [4.0e-4, 4.0e-4, 3.0e-4, 0.0, 0.0, 0.0]}
    motor: {mass: 0.6, rotor_inertia: 1.0e-5, gear_ratio: 100.0}
    friction: {viscous: 0.0, coulomb: 0.0}
    limits: {position: [-3.05, 3.05], velocity: 3.0, effort: 1000.0}
  - name: joint5
    dh: {a: 0.0, alpha: 1.5707963267948966, d: 0.0, offset: 0.0}   # alpha = 90 deg
    link: {mass: 0.3, com: [0.0, 0.0, 0.0], inertia: [2.0e-4, 2.0e-4, 1.5e-4, 0.0, 0.0, 0.0]}
    motor: {mass: 0.5, rotor_inertia: 1.0e-5, gear_ratio: 100.0}
    friction: {viscous: 0.0, coulomb: 0.0}
    limits: {position: [-3.05, 3.05], velocity: 3.0, effort: 1000.0}
  - name: joint6
    dh: {a: 0.0, alpha: 0.0, d: 0.083, offset: 0.0}   # alpha = 0 deg
    link: {mass: 0.2, com: [0.0, 0.0, 0.03], inertia: [1.0e-4, 1.0e-4, 1.0e-4, 0.0, 0.0, 0.0]}
    motor: {mass: 0.4, rotor_inertia: 1.0e-5, gear_ratio: 100.0}
    friction: {viscous: 0.0, coulomb: 0.0}
    limits: {position: [-3.05, 3.05], velocity: 3.0, effort: 1000.0}
