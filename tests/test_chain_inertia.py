"""Full inertia tensors on a Frame: MJCF, Lagrange and recursive models agree with MuJoCo."""

import mujoco
import numpy as np
import pytest

from simgap.models.chain import Chain, Frame, Joint, Move
from simgap.models.lagrange import build_analytic
from simgap.models.mjcf import build_spec
from simgap.models.rnea import build_recursive

FULL = (0.03, 0.04, 0.05, 0.004, -0.003, 0.002)


def _chain(inertia: tuple[float, ...]) -> Chain:
    frames = (
        Frame("link1", "world", (Move("rz", "q1"),), 2.0, (0.05, 0.02, 0.1), inertia),
        Frame("link2", "link1", (Move("tz", 0.3), Move("rx", 0.4), Move("ry", "q2")), 1.5,
              (0.1, -0.03, 0.02), (0.02, 0.025, 0.01, -0.002, 0.001, 0.003)),
        Frame("ee", "link2", (Move("tx", 0.4),)),
    )
    joints = (Joint("q1", (-3.0, 3.0), 50.0), Joint("q2", (-2.0, 2.0), 30.0))
    return Chain(frames, joints)


def _mujoco_terms(model: mujoco.MjModel, q, qd, qdd):
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = q, qd
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    bias = data.qfrc_bias.copy()
    data.qacc[:] = qdd
    mujoco.mj_inverse(model, data)
    return mass, bias, data.qfrc_inverse.copy()


def test_full_inertia_models_match_mujoco():
    """M, bias and inverse dynamics of a chain with off-diagonal inertia equal MuJoCo's."""
    chain = _chain(FULL)
    model = build_spec(chain, "full").compile()
    an, rec = build_analytic(chain), build_recursive(chain)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd, qdd = rng.uniform(-1, 1, (3, 2))
        mass, bias, inv = _mujoco_terms(model, q, qd, qdd)
        np.testing.assert_allclose(np.asarray(an.mass_matrix(q)), mass, atol=1e-10)
        np.testing.assert_allclose(np.asarray(an.bias(q, qd)).ravel(), bias, atol=1e-10)
        np.testing.assert_allclose(np.asarray(an.inverse_dynamics(q, qd, qdd)).ravel(), inv,
                                   atol=1e-10)
        np.testing.assert_allclose(np.asarray(rec.inverse_dynamics(q, qd, qdd)).ravel(), inv,
                                   atol=1e-10)


def test_principal_and_full_forms_agree():
    """A diagonal tensor given as 6 values builds the same model as its 3 principal moments."""
    a = build_spec(_chain((0.03, 0.04, 0.05)), "a").compile()
    b = build_spec(_chain((0.03, 0.04, 0.05, 0.0, 0.0, 0.0)), "b").compile()
    q, qd, qdd = np.array([0.3, -0.7]), np.array([0.5, 1.0]), np.array([-1.0, 2.0])
    for x, y in zip(_mujoco_terms(a, q, qd, qdd), _mujoco_terms(b, q, qd, qdd), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-12)


@pytest.mark.parametrize(("inertia", "match"), [
    ((0.1, 0.1), "3 .principal. or 6"),
    ((0.01, 0.01, 0.05), "triangle"),
    ((0.01, 0.01, 0.01, 0.05, 0.0, 0.0), "positive semi-definite"),
])
def test_bad_inertia_raises(inertia, match):
    """Malformed, non-physical or indefinite tensors are rejected, naming the frame."""
    with pytest.raises(ValueError, match=match):
        Frame("link", "world", (), 1.0, (0, 0, 0), inertia)
