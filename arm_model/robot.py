"""``Robot``: the immutable robot description with the model's algorithms as methods.

Vectors are numpy arrays of length n (rad, rad/s, rad/s^2, N m); poses are 4x4
homogeneous transforms of DH frame n (the flange) in the base frame.
"""
from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arm_model import fast, kinematics, lagrange
from arm_model.description import Joint, parse_description, read_yaml
from arm_model.paths import config_file

_NO_WRENCH = np.zeros(6)


def _frozen(array) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial arm of n revolute joints (standard DH). Built once, never mutated."""

    name: str
    gravity_vector: np.ndarray
    joints: tuple[Joint, ...]
    source: str = "<memory>"
    # derived arrays, computed once (the "model" arrays of the fast path)
    dh: np.ndarray = field(init=False, repr=False)
    _params: np.ndarray = field(init=False, repr=False)
    _viscous: np.ndarray = field(init=False, repr=False)
    _coulomb: np.ndarray = field(init=False, repr=False)
    _bodies: list = field(init=False, repr=False)

    def __post_init__(self):
        setattr_ = object.__setattr__
        setattr_(self, "gravity_vector", _frozen(self.gravity_vector))
        setattr_(self, "dh", _frozen([[j.dh.a, j.dh.alpha, j.dh.d, j.dh.offset]
                                      for j in self.joints]))
        mass, com, tensor = fast.lumped_links(self.joints)
        setattr_(self, "_viscous", _frozen([j.friction.viscous for j in self.joints]))
        setattr_(self, "_coulomb", _frozen([j.friction.coulomb for j in self.joints]))
        setattr_(self, "_params", _frozen(fast.pack(
            self.dh, mass, com, tensor, [j.motor.rotor_inertia for j in self.joints],
            [j.motor.gear_ratio for j in self.joints], self._viscous, self._coulomb,
            self.gravity_vector)))
        setattr_(self, "_bodies", lagrange.bodies(self.joints))

    def __reduce__(self):
        """Pickled as its description and rebuilt: the derived arrays come back read-only,
        the array type every compiled kernel was compiled (and cached) for, not as the
        writable copies pickle would give (a new type: numba would compile again)."""
        return (type(self), (self.name, self.gravity_vector, self.joints, self.source))

    # -- construction -------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path) -> "Robot":
        """Load and validate a robot description; raises DescriptionError naming file and key."""
        name, gravity, joints = parse_description(read_yaml(path), str(path))
        return cls(name, gravity, joints, str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "Robot":
        name, gravity, joints = parse_description(data, source)
        return cls(name, gravity, joints, source)

    @classmethod
    def default(cls) -> "Robot":
        """The paper's arm, ``config/robot.yaml``."""
        return cls.from_yaml(config_file("robot.yaml"))

    # -- description --------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def position_limits(self) -> list[tuple[float, float] | None]:
        return [j.limits.position for j in self.joints]

    @property
    def velocity_limits(self) -> np.ndarray:
        """(n,) rad/s, inf where unlimited."""
        return np.array([np.inf if j.limits.velocity is None else j.limits.velocity
                         for j in self.joints])

    @property
    def effort_limits(self) -> np.ndarray:
        """(n,) N m, inf where unlimited."""
        return np.array([np.inf if j.limits.effort is None else j.limits.effort
                         for j in self.joints])

    @property
    def packed_model(self) -> np.ndarray:
        """The constant model as one flat read-only vector, the first argument of every
        compiled function of ``arm_model.fast`` (for callers compiling their own loops)."""
        return self._params

    def digest(self) -> str:
        """sha256 hex of the description's content (name, gravity and every joint's numbers,
        not its source path): equal for equal robots on any machine, different as soon as
        one number differs."""
        def plain(value):
            if dataclasses.is_dataclass(value):
                return [plain(getattr(value, f.name)) for f in dataclasses.fields(value)]
            if isinstance(value, (np.ndarray, list, tuple)):
                return [plain(x) for x in value]
            return value.hex() if isinstance(value, float) else value
        content = [self.name, plain(self.gravity_vector.tolist()), plain(self.joints)]
        return hashlib.sha256(repr(content).encode()).hexdigest()

    @property
    def body_list(self) -> list:
        """Links and motors as the rigid bodies of the paper's eq. (18)."""
        return self._bodies

    @staticmethod
    def _vector(x) -> np.ndarray:
        return np.ascontiguousarray(x, dtype=float)

    # -- kinematics ---------------------------------------------------------
    def fkine(self, q) -> np.ndarray:
        """4x4 pose of the flange (DH frame n) in the base frame."""
        return fast.frames(self._params, self._vector(q))[-1]

    def frames(self, q) -> np.ndarray:
        """(n+1, 4, 4) poses of DH frames 0..n in the base frame."""
        return fast.frames(self._params, self._vector(q))

    def jacobian(self, q) -> np.ndarray:
        """(6, n) geometric Jacobian at the flange origin, base frame, linear rows first."""
        return fast.jacobian(self._params, self._vector(q))

    def ikine(self, pose, q0=None) -> np.ndarray:
        """Joint vector reaching ``pose`` (4x4), the branch nearest q0 (default: zeros).

        Paper sec. 2: Newton-Raphson for the wrist centre, ZYZ Euler angles for the
        wrist. Raises IKError when unreachable or outside the joint limits.
        """
        seed = np.zeros(self.n) if q0 is None else np.asarray(q0, dtype=float)
        return kinematics.ikine(self.dh, pose, seed, self.position_limits, self._wrist_solver,
                                 lambda _dh, q_arm: fast.frames(self._params, q_arm))

    def _wrist_solver(self, _dh, target, seed):
        return fast.solve_wrist_position(self._params, self._vector(target), self._vector(seed),
                                         kinematics.POSITION_TOLERANCE_M,
                                         kinematics.MAX_NEWTON_STEP_RAD,
                                         kinematics.MAX_NEWTON_ITERATIONS)

    # -- dynamics (fast path) -----------------------------------------------
    def inertia(self, q) -> np.ndarray:
        """B(q), (n, n) kg m^2, paper eq. (18)."""
        return fast.inertia_matrix(self._params, self._vector(q))

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, qd), (n, n), Christoffel form: C qd is the Coriolis/centrifugal torque (eq. 27-28)."""
        return fast.coriolis(self._params, self._vector(q), self._vector(qd))

    def gravity(self, q) -> np.ndarray:
        """G(q), (n,) N m, paper eq. (29)."""
        zero = np.zeros(self.n)
        return fast.inverse_dynamics(self._params, self._vector(q), zero, zero, _NO_WRENCH)

    def friction(self, qd) -> np.ndarray:
        """Fv qd + Fs sgn(qd), (n,) N m."""
        qd = self._vector(qd)
        return self._viscous * qd + self._coulomb * np.sign(qd)

    def nonlinear_effects(self, q, qd, wrench=None) -> np.ndarray:
        """N = C qd + Fv qd + Fs sgn(qd) + G + J^T F_e (paper eq. 31), (n,) N m."""
        return self.inverse_dynamics(q, qd, np.zeros(self.n), wrench)

    def inverse_dynamics(self, q, qd, qdd, wrench=None) -> np.ndarray:
        """tau = B qdd + C qd + Fv qd + Fs sgn(qd) + G + J^T F_e (paper eq. 30), (n,) N m.

        wrench: (6,) N, N m, base frame, exerted by the flange on the environment.
        """
        return fast.inverse_dynamics(self._params, self._vector(q), self._vector(qd),
                                     self._vector(qdd),
                                     _NO_WRENCH if wrench is None else self._vector(wrench))

    def forward_dynamics(self, q, qd, tau, wrench=None) -> np.ndarray:
        """qdd = B^-1 (tau - N), by Cholesky (paper eq. 32), (n,) rad/s^2."""
        return fast.forward_dynamics(self._params, self._vector(q), self._vector(qd),
                                     self._vector(tau),
                                     _NO_WRENCH if wrench is None else self._vector(wrench))

    # -- energy ---------------------------------------------------------------
    def kinetic_energy(self, q, qd) -> float:
        """K = 1/2 qd^T B qd, J."""
        qd = self._vector(qd)
        return 0.5 * float(qd @ self.inertia(q) @ qd)

    def potential_energy(self, q) -> float:
        """U = -sum m g^T r_c, J (zero at the base origin)."""
        return lagrange.potential_energy(self.dh, self._bodies, self._vector(q),
                                         self.gravity_vector)
