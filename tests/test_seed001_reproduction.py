"""seed 001's experiment: the replay integrates the same dynamics MuJoCo does, and writes its outputs."""

import json

import mujoco
import numpy as np

from simgap.models.arm6 import paper
from simgap.models.arm6.reproduce import READINGS, reproduce, simulate
from simgap.models.arm6.robot import make_arm6


def test_replay_matches_mujoco_under_the_papers_forces():
    """Integrating the Lagrange model under the paper's Q equals a MuJoCo run with the same forces."""
    params, q_force = READINGS["si"]
    t = np.linspace(0.0, 0.5, 6)
    q_model = simulate(params, q_force, t)
    robot = make_arm6(**params)
    model = robot.model()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    model.opt.timestep = 1e-4
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    data = mujoco.MjData(model)
    ids = [model.joint(n).id for n in robot.joint_names]
    data.qfrc_applied[model.jnt_dofadr[ids]] = q_force
    mujoco.mj_step(model, data, nstep=5000)
    np.testing.assert_allclose(data.qpos[model.jnt_qposadr[ids]], q_model[-1], atol=1e-6)


def test_series_solution_is_not_at_rest_at_t0():
    """The paper's series starts away from q = 0, unlike its closed forms for q5, q6 (reported)."""
    q0 = paper.series_solution(np.array([0.0]))[0]
    assert np.abs(q0).max() > 0.2
    np.testing.assert_allclose(paper.closed_form_q56(np.array([0.0]), 0.01, 0.01, 20, 20), 0.0)


def test_reproduce_writes_table_plot_and_csv(tmp_path):
    """reproduce() writes summary.json/.md, fig6.png and one CSV per units reading."""
    summary = reproduce(tmp_path, t_end=1.0, n=11)
    assert set(summary) == set(READINGS)
    for name in ["summary.json", "summary.md", "fig6.png", "trajectory_si.csv",
                 "trajectory_paper_units.csv"]:
        assert (tmp_path / name).stat().st_size > 0
    data = np.loadtxt(tmp_path / "trajectory_si.csv", delimiter=",", skiprows=1)
    assert data.shape == (11, 1 + 6 + 6 + 2 + 6)
    assert json.loads((tmp_path / "summary.json").read_text())["t_end"] == 1.0
