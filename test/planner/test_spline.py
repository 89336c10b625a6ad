"""Joint cubic splines against the paper's own segment formula, knot continuity, end conditions,
and the controller's quintic Hermite reproducing them exactly."""
import numpy as np
import pytest

from arm_control.reference import JointTrajectory
from arm_planner import hold, joint_spline, to_trajectory
from arm_planner.errors import PathError


def paper_natural_spline(times, values, t):
    """The paper's sec. 4 natural cubic spline, written out independently of scipy.

    Second derivatives M at the knots from eq. (16) (M = 0 at both end knots):
    h_i M_(i-1) + 2 (h_i + h_(i+1)) M_i + h_(i+1) M_(i+1)
        = 6 (P_(i+1) - P_i) / h_(i+1) - 6 (P_i - P_(i-1)) / h_i,
    then on [t_(i-1), t_i] (the formula after Fig. 4):
    P(t) = M_(i-1) (t_i - t)^3 / (6 h) + (P_(i-1) / h - M_(i-1) h / 6) (t_i - t)
         + M_i (t - t_(i-1))^3 / (6 h) + (P_i / h - M_i h / 6) (t - t_(i-1)).
    """
    m = len(times)
    h = np.diff(times)
    a = np.zeros((m, m))
    rhs = np.zeros(m)
    a[0, 0] = a[-1, -1] = 1.0
    for i in range(1, m - 1):
        a[i, i - 1], a[i, i], a[i, i + 1] = h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i]
        rhs[i] = (6.0 * (values[i + 1] - values[i]) / h[i]
                  - 6.0 * (values[i] - values[i - 1]) / h[i - 1])
    second = np.linalg.solve(a, rhs)
    i = np.clip(np.searchsorted(times, t, side="right"), 1, m - 1)
    t0, t1, hh = times[i - 1], times[i], times[i] - times[i - 1]
    return (second[i - 1] * (t1 - t) ** 3 / (6 * hh)
            + (values[i - 1] / hh - second[i - 1] * hh / 6) * (t1 - t)
            + second[i] * (t - t0) ** 3 / (6 * hh)
            + (values[i] / hh - second[i] * hh / 6) * (t - t0))


@pytest.fixture
def knots(rng):
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.6, size=11))])
    positions = rng.uniform(-1.5, 1.5, size=(len(times), 6))
    return times, positions


def test_natural_spline_is_the_papers_segment_formula(knots):
    times, positions = knots
    spline = joint_spline(times, positions, "natural")
    t = np.linspace(times[0], times[-1], 2001)
    for j in range(positions.shape[1]):
        expected = paper_natural_spline(times, positions[:, j], t)
        assert np.abs(spline(t)[:, j] - expected).max() < 1e-12


@pytest.mark.parametrize("kind", ["natural", "clamped"])
def test_position_velocity_acceleration_continuous_at_every_knot(knots, kind):
    times, positions = knots
    spline = joint_spline(times, positions, kind)
    # Evaluate each interior knot's neighbouring polynomials at the knot, from both sides.
    left, right = spline.c[:, :-1, :], spline.c[:, 1:, :]
    h = np.diff(times)[:-1, None]
    for order in range(3):
        from_left = sum(left[3 - p] * h ** (p - order) * np.prod(np.arange(p, p - order, -1))
                        for p in range(order, 4))
        from_right = right[3 - order] * np.prod(np.arange(order, 0, -1))
        assert np.abs(from_left - from_right).max() < 1e-9 * max(1.0, np.abs(from_right).max())
    assert np.abs(spline(times) - positions).max() < 1e-12  # it interpolates the via points


def test_end_conditions(knots):
    times, positions = knots
    natural = joint_spline(times, positions, "natural")
    clamped = joint_spline(times, positions, "clamped")
    ends = times[[0, -1]]
    assert np.abs(natural(ends, 2)).max() < 1e-12
    assert np.abs(clamped(ends, 1)).max() < 1e-12
    # the two differ: natural starts moving, clamped starts at rest with an acceleration
    assert np.abs(natural(ends, 1)).max() > 1e-2
    assert np.abs(clamped(ends, 2)).max() > 1e-2


def test_two_point_clamped_spline_is_the_rest_to_rest_cubic():
    spline = joint_spline([0.0, 2.0], [[0.0], [1.0]], "clamped")
    t = np.linspace(0.0, 2.0, 101)
    s = t / 2.0
    assert np.abs(spline(t)[:, 0] - (3 * s ** 2 - 2 * s ** 3)).max() < 1e-15


@pytest.mark.parametrize("kind", ["natural", "clamped"])
def test_controller_sampling_reproduces_the_spline(knots, kind):
    times, positions = knots
    spline = joint_spline(times, positions, kind)
    trajectory = to_trajectory(spline, [f"joint{k + 1}" for k in range(6)])
    assert isinstance(trajectory, JointTrajectory)
    assert np.array_equal(trajectory.times, times)
    grid = np.linspace(times[0], times[-1], 5001)
    worst = max(np.abs(trajectory.sample(t)[0] - spline(t)).max() for t in grid)
    assert worst < 1e-12
    # velocities on [t0, t_end): from the last knot on the controller holds the end at rest
    worst_velocity = max(np.abs(trajectory.sample(t)[1] - spline(t, 1)).max() for t in grid[:-1])
    assert worst_velocity < 1e-9


def test_hold_is_one_point_at_rest_at_time_zero():
    trajectory = hold(["a", "b"], [0.5, -0.25])
    assert trajectory.times.tolist() == [0.0]
    q, qd, qdd = trajectory.sample(0.7)
    assert q.tolist() == [0.5, -0.25] and not qd.any() and not qdd.any()


def test_bad_spline_inputs_are_named():
    with pytest.raises(PathError, match="spline: expected one of"):
        joint_spline([0.0, 1.0], [[0.0], [1.0]], "quintic")
    with pytest.raises(PathError, match=r"times\[2\]: expected strictly increasing"):
        joint_spline([0.0, 1.0, 1.0], [[0.0], [1.0], [2.0]], "natural")
    with pytest.raises(PathError, match="at least 2 knot times"):
        joint_spline([0.0], [[0.0]], "natural")
