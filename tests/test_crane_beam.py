"""crane: the flexible boom (distributed Euler-Bernoulli beam) against the beam formulas."""

import math

import mujoco
import numpy as np
import pytest

import simgap
from simgap.models.crane import CraneParams
from simgap.models.crane.beam import beam_frequencies, bending_frequencies, cantilever_frequencies


def beam_errors(n):
    robot = simgap.load_robot("crane", pcd=0, flexible_segments=n)
    model = robot.model()
    joints = robot.elastic_joints
    got = np.stack([bending_frequencies(model, list(joints[0::2])),
                    bending_frequencies(model, list(joints[1::2]))], axis=1)
    ref = beam_frequencies(robot.params, 2)
    return np.abs(got / ref - 1)


def test_cantilever_formula_matches_tabulated_roots():
    """beta_n L of a bare cantilever (1.8751, 4.6941) and with tip mass ratio 1 (1.2479)."""
    np.testing.assert_allclose(np.sqrt(cantilever_frequencies(1, 1, 1, n=2)), [1.87510, 4.69409],
                               atol=1e-5)
    assert math.sqrt(cantilever_frequencies(1, 1, 1, tip_mass=1.0, n=1)[0]) == pytest.approx(
        1.24792, abs=1e-5)


def test_flexible_boom_first_two_frequencies_match_beam_formula():
    """N = 8 segments: the first 2 bending frequencies of both planes are within 1 % of the formula."""
    assert np.all(beam_errors(8) < 0.01)


def test_flexible_boom_frequencies_converge_quadratically():
    """Doubling N twice (4 -> 16) cuts the frequency error by more than 8 (O(1/N^2))."""
    coarse, fine = beam_errors(4), beam_errors(16)
    assert np.all(fine < coarse / 8)
    assert np.all(fine < 0.003)


def test_flexible_boom_static_sag_matches_beam_formula():
    """Horizontal boom under gravity: tip sag equals P L^3/3EI + w L^4/8EI within 2 %."""
    robot = simgap.load_robot("crane", pcd=0, flexible_segments=10)
    p = robot.params
    model = robot.model()
    data = mujoco.MjData(model)
    data.qpos[:3] = [0.0, 0.0, 14.0]
    stiff = model.jnt_stiffness[3:]
    for _ in range(30):  # fixed point of K q'' = gravity load
        mujoco.mj_forward(model, data)
        data.qpos[3:] = -data.qfrc_bias[3:] / stiff
    mujoco.mj_kinematics(model, data)
    sag = p.d_r1 - data.body("ee").xpos[2]
    ei = p.bending_stiffness[0]
    L = p.link_length
    expected = p.payload_mass * p.gravity * L**3 / (3 * ei) + (
        p.mass_per_length * p.gravity * L**4 / (8 * ei))
    assert sag == pytest.approx(expected, rel=0.02)


def test_flexible_boom_keeps_names_and_divides_the_timestep():
    """The beam model keeps q1 q2 q3 and ee, adds beam<i>_v/_l, and substeps the nominal step."""
    robot = simgap.load_robot("crane", pcd=0, flexible_segments=6)
    model = robot.model()
    assert robot.joint_names == ("q1", "q2", "q3")
    assert robot.elastic_joints[:2] == ("beam1_v", "beam1_l") and len(robot.elastic_joints) == 12
    assert model.body("ee").mass[0] == pytest.approx(robot.params.payload_mass)
    ratio = CraneParams().timestep / model.opt.timestep
    assert ratio == pytest.approx(round(ratio)) and ratio >= 1
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_one_pcd_default_stiffness_gives_close_first_frequency():
    """The seed's k=1 model with alpha from E I has its first frequency within 3 % of the beam's."""
    robot = simgap.load_robot("crane", pcd=1)
    model = robot.model()
    got = [bending_frequencies(model, ["q4"], n=1)[0], bending_frequencies(model, ["q5"], n=1)[0]]
    np.testing.assert_allclose(got, beam_frequencies(robot.params, 1)[0], rtol=0.03)
