"""The ``joint_elasticity`` effect: a spring-damper between an encoder-side rotor and its link."""

import mujoco
import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import JointElasticity, Plant, parse_spec, to_spec


@pytest.fixture(scope="module")
def robot():
    return load_robot("arm6")


def _mid(robot) -> np.ndarray:
    lo, hi = robot.joint_range
    return 0.5 * (lo + hi)


def _gravity(robot, q: np.ndarray) -> np.ndarray:
    z = np.zeros_like(q)
    return np.asarray(robot.analytic().inverse_dynamics(q, z, z)).ravel()


def test_spec_string_builds_the_effect_and_round_trips(robot):
    """``joint_elasticity:q2:...`` parses into the effect and back."""
    e = parse_spec("joint_elasticity:q2:stiffness=20000,damping=50,rotor=0.5", robot)
    assert e == JointElasticity(location="q2", stiffness=20000.0, damping=50.0, rotor=0.5)
    assert parse_spec(to_spec(e), robot) == e


def test_static_deflection_is_gravity_torque_over_stiffness(robot):
    """Holding q2 against gravity, the motor leads the link by tau / stiffness, at rest."""
    k = 2e4
    plant = Plant(robot, (JointElasticity(location="q2", stiffness=k, damping=50.0, rotor=0.5),))
    m, d = plant.model, plant.data
    q0 = _mid(robot)
    g = _gravity(robot, q0)
    assert abs(g[1]) > 100.0  # q2 carries a real gravity load here
    link = m.jnt_qposadr[m.joint("q2_link").id]
    plant.set_state(q0, np.zeros(6))
    d.qpos[plant.qpos_idx[1]] = q0[1] + g[1] / k
    d.ctrl[:] = g
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-6
    # and a run from rest with the spring relaxed settles there (damped)
    plant.set_state(q0, np.zeros(6))
    for _ in range(1500):
        plant.step(g, plant.substeps)
    deflection = d.qpos[plant.qpos_idx[1]] - d.qpos[link]
    assert deflection == pytest.approx(g[1] / k, rel=0.02)


def test_encoder_reads_the_motor_side(robot):
    """The plant's measured q2 is the rotor joint, not the link."""
    plant = Plant(robot, (JointElasticity(location="q2", stiffness=2e4, damping=50.0, rotor=0.5),))
    m = plant.model
    assert m.joint(int(np.flatnonzero(m.jnt_qposadr == plant.qpos_idx[1])[0])).name == "q2"
    assert "q2_link" in {m.joint(i).name for i in range(m.njnt)}


def test_very_stiff_transmission_behaves_nominally(robot):
    """A stiffer spring tracks the nominal joint closer over a short open-loop run."""
    q0 = _mid(robot)
    u = _gravity(robot, q0) + np.array([0, 0, 0, 20.0, 0, 0])

    def run(effects, substeps=None):
        def fine(spec):  # the nominal model on the elastic plant's finer physics step
            spec.option.timestep = robot.chain.timestep / substeps

        p = Plant(robot, effects, scene=fine if substeps else None)
        p.set_state(q0, np.zeros(6))
        for _ in range(100):
            p.step(u, p.substeps)
        return p.joint_state()[0][3], p.substeps

    q_stiff, n_sub = run((JointElasticity(location="q4", stiffness=1e5, damping=50.0,
                                          rotor=0.01),))
    assert n_sub > 1  # the stiff spring gets a smaller physics step
    q_nom, _ = run((), n_sub)
    q_soft, _ = run((JointElasticity(location="q4", stiffness=1e4, damping=20.0, rotor=0.01),))
    moved = abs(q_nom - q0[3])
    assert moved > 0.05
    assert abs(q_stiff - q_nom) < 0.05 * moved
    assert abs(q_stiff - q_nom) < 0.5 * abs(q_soft - q_nom)


@pytest.mark.parametrize("text, match", [
    ("joint_elasticity:q9:stiffness=1e4", "unknown joint"),
    ("joint_elasticity:q2:stiffness=-1", "stiffness must be > 0"),
    ("joint_elasticity:q2:damping=-1", "damping must be >= 0"),
    ("joint_elasticity:q2:rotor=0", "rotor must be > 0"),
    ("joint_elasticity:q2:stiffness=1e12,rotor=1e-6", "too fast"),
    ("joint_elasticity:q2:mass=1", "unknown parameter"),
])
def test_bad_parameters_raise_one_clear_error(robot, text, match):
    """Bad locations and parameters are one ValueError naming the problem."""
    with pytest.raises(ValueError, match=match):
        parse_spec(text, robot)
