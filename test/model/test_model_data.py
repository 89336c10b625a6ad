"""The fast path's named Model and Data hold what their names say: ``unpack`` gives back the
arrays ``pack`` was given, and ``make_data`` gives every field memory of its own, of the shape
its comment in ``arm_model.fast`` documents (the dynamics themselves are tested elsewhere)."""
import itertools

import numpy as np
import pytest

from arm_model import fast


@pytest.mark.parametrize("n", [1, 6, 7])
def test_unpack_names_the_arrays_pack_was_given(rng, n):
    given = {"dh": rng.normal(size=(n, 4)), "mass": rng.uniform(0.1, 5.0, n),
             "com": rng.normal(size=(n, 3)), "inertia": rng.normal(size=(n, 3, 3)),
             "rotor": rng.uniform(0.0, 1e-3, n), "ratio": rng.uniform(1.0, 100.0, n),
             "viscous": rng.uniform(0.0, 1.0, n), "coulomb": rng.uniform(0.0, 1.0, n),
             "gravity": rng.normal(size=3)}
    model = fast.unpack(fast.pack(**given))
    assert isinstance(model, fast.Model)
    assert model._fields == (*given, "trig")
    for name, array in given.items():
        np.testing.assert_array_equal(getattr(model, name), array, err_msg=name)
    alpha = given["dh"][:, 1]
    np.testing.assert_array_equal(model.trig, np.column_stack([np.cos(alpha), np.sin(alpha)]))


def _documented_shapes(n):
    square, column, frames = (3, 3), (3, n), (n + 1,)
    return {"rot": (n, 3, 3), "pos": (n, 3), "poses": (n + 1, 4, 4), "w": (*frames, 3),
            "wd": (*frames, 3), "acc": (*frames, 3), "ac": (n, 3), "spin_rate": (n,),
            "rotor_moment": (n, 3), "tip_force": (3,), "tip_moment": (3,), "base_accel": (3,),
            "flange_rotation": square, "rotation_step": square, "zeros": (n,), "bias": (n,),
            "inertia_matrix": (n, n), "cholesky": (n, n), "half_solve": (n,),
            "net_torque": (n,), "momentum": column, "angular": column,
            "world_inertia": square, "rotated": square, "rotor_axis": (n,)}


@pytest.mark.parametrize("n", [1, 6, 7])
def test_make_data_gives_each_field_its_own_zeroed_memory_of_its_shape(n):
    data = fast.make_data(n)
    assert isinstance(data, fast.Data)
    shapes = _documented_shapes(n)
    assert data._fields == tuple(shapes)
    for name, shape in shapes.items():
        array = getattr(data, name)
        assert array.shape == shape, name
        assert array.flags.c_contiguous, name
        assert not array.any(), name  # zeroed: the bias reads ``zeros`` as qdd = 0
    for (one, a), (other, b) in itertools.combinations(data._asdict().items(), 2):
        assert not np.shares_memory(a, b), (one, other)
