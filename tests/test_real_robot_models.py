"""kr300 and tx40: the generated MuJoCo model and the CasADi model agree; gravity meets the data."""

from pathlib import Path

import numpy as np
import pytest
from model_checks import mujoco_terms, rel_err

import simgap
from simgap.models.kr300 import Kr300Params
from simgap.models.tx40 import Tx40Params

KUKA_DATA = Path("/work/shared/realdata/kuka_kr300_weigand2021")
TX40_DATA = Path("/work/shared/realdata/staubli_tx40_figaroh")


@pytest.fixture(scope="module", params=["kr300", "tx40"])
def robot_model(request):
    robot = simgap.load_robot(request.param)
    model = robot.model()
    ids = [model.joint(n).id for n in robot.joint_names]
    return robot, model, model.jnt_qposadr[ids], model.jnt_dofadr[ids]


def test_mass_bias_inverse_dynamics_match_mujoco(robot_model):
    """M(q), h(q, qd) and inverse dynamics agree with mj_fullM / qfrc_bias / mj_inverse to 1e-8."""
    robot, model, qadr, vadr = robot_model
    an = robot.analytic()
    rng = np.random.default_rng(7)
    lo, hi = robot.joint_range
    for _ in range(20):
        q = rng.uniform(lo, hi)
        qd, qdd = rng.normal(0, 1.0, 6), rng.normal(0, 3.0, 6)
        mass, bias, inv = mujoco_terms(model, qadr, vadr, q, qd, qdd)
        assert rel_err(an.mass_matrix(q), mass) < 1e-8
        assert rel_err(an.bias(q, qd), bias) < 1e-8
        assert rel_err(an.inverse_dynamics(q, qd, qdd), inv) < 1e-8


def test_armature_is_reflected_rotor_inertia():
    """The KR300's joint armature is Jm G^2 (axis 6: 0.00173 x 154.32^2 = 41.2 kg m^2)."""
    robot = simgap.load_robot("kr300")
    model = robot.model()
    p = Kr300Params()
    for k, name in enumerate(robot.joint_names):
        assert model.dof_armature[model.joint(name).dofadr[0]] == pytest.approx(
            p.motor_inertia[k] * p.gear_ratio[k] ** 2)
    assert p.armature[5] == pytest.approx(41.2, abs=0.05)


def test_kr300_tool_frame_at_zero():
    """At q = 0 the KR300's tool is 2.74 m forward, 0.634 m up (base trotx(180), DH of the file)."""
    an = simgap.load_robot("kr300").analytic()
    np.testing.assert_allclose(an.ee_position(np.zeros(6)).full().ravel(), [2.74, 0.0, 0.634],
                               atol=1e-6)


def test_tx40_masses_from_urdf():
    """The TX40's MuJoCo bodies carry the URDF's link masses."""
    model = simgap.load_robot("tx40").model()
    np.testing.assert_allclose([model.body(f"link{k}").mass[0] for k in range(1, 7)],
                               Tx40Params().mass)


@pytest.mark.parametrize(("kwargs", "match"), [({"mass": (1.0,) * 5}, "mass"),
                                               ({"gear_ratio": (0.0,) * 6}, "gear_ratio")])
def test_kr300_invalid_parameter_raises(kwargs, match):
    """A wrong-length or non-positive KR300 parameter is a ValueError naming it."""
    with pytest.raises(ValueError, match=match):
        simgap.load_robot("kr300", **kwargs)


def _slow_rows(qd, limit):
    rows = np.all(np.abs(qd) < limit, axis=1)
    assert rows.sum() >= 10
    return rows


@pytest.mark.skipif(not KUKA_DATA.is_dir(), reason="KR300 data folder absent")
def test_kr300_gravity_matches_slow_samples():
    """At near-standstill the measured axis-3 and axis-5 torques are the nominal gravity within x2."""
    from simgap.sim2real.real import kuka

    ds = kuka.load_run("A")
    rows = _slow_rows(ds.qd, 0.01)
    an = simgap.load_robot("kr300").analytic()
    z = np.zeros(6)
    grav = np.array([an.inverse_dynamics(q, z, z).full().ravel() for q in ds.q[rows]])
    for j in (2, 4):
        ratio = np.mean(ds.u[rows, j]) / np.mean(grav[:, j])
        assert 0.5 < ratio < 2.0, (j, ratio)


@pytest.mark.skipif(not TX40_DATA.is_dir(), reason="TX40 data folder absent")
def test_tx40_gravity_matches_slow_samples():
    """At near-standstill the TX40's measured joint-2 torque is the nominal gravity within 20 %."""
    from simgap.sim2real.real import tx40

    ds = tx40.load_run()
    rows = _slow_rows(ds.qd, 0.02)
    an = simgap.load_robot("tx40").analytic()
    z = np.zeros(6)
    grav = np.array([an.inverse_dynamics(q, z, z).full().ravel() for q in ds.q[rows]])
    ratio = np.mean(ds.u[rows, 1]) / np.mean(grav[:, 1])
    assert 0.8 < ratio < 1.2, ratio


@pytest.mark.skipif(not KUKA_DATA.is_dir(), reason="KR300 data folder absent")
def test_kuka_converter_link_side_torque_and_velocity():
    """The KR300 dataset's u is motor torque x gear ratio and qd the derivative of q."""
    from simgap.sim2real.real import kuka

    ds = kuka.load_run("B")
    table, col = kuka._read("B", KUKA_DATA)
    assert ds.robot == "kr300" and ds.q.shape == (2501, 6)
    assert ds.dt == pytest.approx(0.004, rel=1e-6)
    np.testing.assert_allclose(ds.u[:, 1], table[:, col["torque_abs_Nm_2"]] * 267.428571)
    vel = np.deg2rad(table[:, col["vel_motor_deg_s_3"]])
    assert np.sqrt(np.mean((ds.qd[1:, 2] - vel[1:]) ** 2)) < 0.05 * np.std(vel)
    with pytest.raises(ValueError, match="run"):
        kuka.load_run("D")


@pytest.mark.skipif(not TX40_DATA.is_dir(), reason="TX40 data folder absent")
def test_tx40_converter_decouples_wrist_and_decimates():
    """The TX40 dataset is at 500 Hz, q6 = theta6/32 - q5, and tau5 carries motor 6's torque."""
    from simgap.sim2real.real import tx40

    q, tau = tx40.joint_side(TX40_DATA)
    theta = np.loadtxt(TX40_DATA / "pos_read_data.csv", delimiter=",", skiprows=1)
    tau_m = np.loadtxt(TX40_DATA / "curr_data.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(q[:, 5], theta[:, 5] / 32 - q[:, 4], atol=1e-12)
    np.testing.assert_allclose(tau[:, 4], 45 * tau_m[:, 4] + 32 * tau_m[:, 5], atol=1e-9)
    ds = tx40.load_run(TX40_DATA)
    assert ds.dt == pytest.approx(0.002) and ds.n_samples == 4400
    with pytest.raises(ValueError, match="rate"):
        tx40.load_run(TX40_DATA, rate=300.0)
