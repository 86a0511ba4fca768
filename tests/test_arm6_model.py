"""arm6: the generated MuJoCo model, the CasADi analytic model and seed 001's formulas agree."""

import mujoco
import numpy as np
import pytest
from model_checks import mujoco_terms, random_states, rel_err

import simgap
from simgap.models.arm6 import Arm6Params, paper


@pytest.fixture(scope="module")
def arm6():
    robot = simgap.load_robot("arm6")
    model = robot.model()
    ids = [model.joint(n).id for n in robot.joint_names]
    return robot, model, model.jnt_qposadr[ids], model.jnt_dofadr[ids]


def test_ee_position_matches_paper_closed_form(arm6):
    """analytic ee_position and MuJoCo's ee body both equal the paper's x06, y06, z06."""
    robot, model, qadr, _ = arm6
    data = mujoco.MjData(model)
    an = robot.analytic()
    for q, _, _ in random_states(robot, 20):
        expected = paper.gripper_position(q, robot.params)
        np.testing.assert_allclose(an.ee_position(q).full().ravel(), expected, atol=1e-12)
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.body("ee").xpos, expected, atol=1e-12)


def test_potential_energy_matches_paper(arm6):
    """The Lagrangian's potential energy equals the paper's printed P(q)."""
    robot, *_ = arm6
    an = robot.analytic()
    for q, qd, _ in random_states(robot, 10):
        _, pot = an.energy(q, qd)
        assert float(pot) == pytest.approx(paper.potential_energy(q, robot.params), rel=1e-12)


def test_mass_bias_inverse_dynamics_match_mujoco(arm6):
    """M(q), h(q, qd) and inverse dynamics agree with mj_fullM / qfrc_bias / mj_inverse to 1e-8."""
    robot, model, qadr, vadr = arm6
    an = robot.analytic()
    for q, qd, qdd in random_states(robot, 50, seed=1):
        mass, bias, inv = mujoco_terms(model, qadr, vadr, q, qd, qdd)
        assert rel_err(an.mass_matrix(q), mass) < 1e-8
        assert rel_err(an.bias(q, qd), bias) < 1e-8
        assert rel_err(an.inverse_dynamics(q, qd, qdd), inv) < 1e-8


def test_forward_dynamics_inverts_inverse_dynamics(arm6):
    """forward_dynamics(q, qd, inverse_dynamics(q, qd, qdd)) returns qdd."""
    robot, *_ = arm6
    an = robot.analytic()
    for q, qd, qdd in random_states(robot, 10, seed=2):
        u = an.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(an.forward_dynamics(q, qd, u).full().ravel(), qdd, atol=1e-9)


def test_mass_matrix_symmetric_positive_definite(arm6):
    """M(q) is symmetric with positive eigenvalues."""
    robot, *_ = arm6
    an = robot.analytic()
    for q, _, _ in random_states(robot, 50, seed=3):
        mass = an.mass_matrix(q).full()
        np.testing.assert_allclose(mass, mass.T, atol=1e-12)
        assert np.linalg.eigvalsh(mass).min() > 0


def test_slide_inertia_includes_link2(arm6):
    """M33 = m2 + ... + m6: link 2's mass point rides on the slide (the paper's q3 equation omits m2)."""
    robot, *_ = arm6
    p = robot.params
    mass = robot.analytic().mass_matrix(np.array([0.3, 0.2, 0.1, 0.4, 0.0, 0.0])).full()
    assert mass[2, 2] == pytest.approx(p.m2 + p.m3 + p.m4 + p.m5 + p.m6)


def test_energy_conserved_unforced_undamped(arm6):
    """An unforced, undamped MuJoCo run (RK4) conserves T + P, computed as MuJoCo and as the seed does."""
    robot, _, qadr, vadr = arm6
    model = mujoco.MjModel.from_xml_string(robot.mjcf())
    data = mujoco.MjData(model)
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT  # a free swing, no limit impacts
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    data.qpos[qadr] = [0.0, 0.6, 0.2, 0.3, 0.0, 0.0]
    data.qvel[vadr] = [0.8, 0.0, 0.0, 0.0, 0.5, 0.3]
    an = robot.analytic()
    seed_energy, mujoco_energy = [], []
    for _ in range(1000):  # 2 s
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        kin, pot = an.energy(data.qpos[qadr], data.qvel[vadr])
        seed_energy.append(float(kin) + float(pot))
        mujoco_energy.append(data.energy.sum())
    np.testing.assert_allclose(seed_energy, mujoco_energy, rtol=1e-10)
    drift = (max(seed_energy) - min(seed_energy)) / abs(seed_energy[0])
    assert drift < 1e-6


def test_mjcf_joint_and_actuator_names(arm6):
    """The MJCF has joints q1..q6, one gear-1 motor per joint in order, and a body named ee."""
    robot, model, *_ = arm6
    assert robot.joint_names == ("q1", "q2", "q3", "q4", "q5", "q6")
    assert [model.actuator(k).name for k in range(model.nu)] == list(robot.joint_names)
    for k, name in enumerate(robot.joint_names):
        assert model.actuator_trnid[k, 0] == model.joint(name).id
        assert model.actuator_gear[k, 0] == 1.0
        np.testing.assert_allclose(model.actuator_ctrlrange[k], [-robot.effort[k], robot.effort[k]])
    assert model.body("ee").id > 0
    np.testing.assert_allclose(model.body_mass[1:7], [200, 60, 30, 20, 20, 20])


def test_packaged_mjcf_in_sync(arm6):
    """The committed models/arm6/arm6.xml is what mjcf() generates (regenerate with simgap models)."""
    from importlib.resources import files

    robot, *_ = arm6
    assert files("simgap.models.arm6").joinpath("arm6.xml").read_text() == robot.mjcf()


def test_mjcf_round_trips_through_xml(arm6):
    """The MJCF text compiles to the same dynamics as the spec."""
    robot, model, qadr, vadr = arm6
    reloaded = mujoco.MjModel.from_xml_string(robot.mjcf())
    for q, qd, qdd in random_states(robot, 5, seed=4):
        a = mujoco_terms(model, qadr, vadr, q, qd, qdd)
        b = mujoco_terms(reloaded, qadr, vadr, q, qd, qdd)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


def test_unknown_robot_raises():
    """An unknown robot name is a ValueError naming it."""
    with pytest.raises(ValueError, match="nosuchbot"):
        simgap.load_robot("nosuchbot")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"m3": -1.0}, "m3"), ({"a4": 0.0}, "a4"), ({"q2_range": (1.0, 1.0)}, "q2_range"),
     ({"q5_effort": -2.0}, "q5_effort"), ({"m1": float("nan")}, "m1"), ({"mass": 3.0}, "mass")],
)
def test_invalid_parameter_raises(kwargs, match):
    """A negative mass, zero length, empty range, bad effort, NaN or unknown name is a ValueError naming it."""
    with pytest.raises(ValueError, match=match):
        simgap.load_robot("arm6", **kwargs)


def test_params_override():
    """load_robot passes parameters through to both models."""
    robot = simgap.load_robot("arm6", m6=25.0)
    assert robot.params == Arm6Params(m6=25.0)
    assert robot.model().body("link6").mass[0] == 25.0
