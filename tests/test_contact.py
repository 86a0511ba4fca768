"""Contact disturbances: Poisson pushes through xfrc_applied, and the work surface."""

from __future__ import annotations

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import Contact, Plant

HOME = np.array([0.0, 0.3, 0.1, 0.6, 0.0, 0.0])


@pytest.fixture(scope="module")
def robot():
    return load_robot("arm6")


def _run_pushes(robot, contact: Contact, seconds: float, seed: int = 0):
    """Drive the push clock alone (no physics) and record the total applied force per substep."""
    plant = Plant(robot, [contact])
    rt = plant.runtimes[0]
    rt.reset(np.random.default_rng(seed))
    n = int(round(seconds / plant.model.opt.timestep))
    forces = np.empty((n, 3))
    for k in range(n):
        plant.data.xfrc_applied[:] = 0.0
        rt.before_substep(plant.model, plant.data)
        forces[k] = plant.data.xfrc_applied[:, :3].sum(axis=0)
    return rt, forces, plant


def test_pushes_arrive_at_the_given_rate(robot):
    """Over 200 s at 2 pushes/s about 400 pushes start (within 4 Poisson standard deviations)."""
    rt, forces, _ = _run_pushes(robot, Contact(rate=2.0, force=40.0, duration=0.05), 200.0)
    assert abs(rt.n_pushes - 400) < 4 * np.sqrt(400)
    # Poisson with overlaps: the fraction of time under a push is 1 - exp(-rate duration).
    busy = np.mean(np.linalg.norm(forces, axis=1) > 0)
    assert busy == pytest.approx(1 - np.exp(-2.0 * 0.05), abs=0.02)


def test_a_single_push_has_the_given_force_and_duration(robot):
    """Each push is ``force`` N on one mass-carrying link, for ``duration`` s."""
    rt, forces, plant = _run_pushes(robot, Contact(rate=0.2, force=40.0, duration=0.1), 60.0)
    magnitudes = np.linalg.norm(forces, axis=1)
    single = magnitudes[(magnitudes > 0) & (magnitudes < 41)]
    np.testing.assert_allclose(single, 40.0, rtol=1e-12)
    on = np.flatnonzero(magnitudes > 0)
    runs = np.split(on, np.flatnonzero(np.diff(on) > 1) + 1)
    lengths = np.array([len(r) for r in runs]) * plant.model.opt.timestep
    assert np.median(lengths) == pytest.approx(0.1, abs=plant.model.opt.timestep)


def test_pushes_hit_the_named_body_only(robot):
    """``bodies="link4"`` puts every push on link4 at its centre of mass (no torque)."""
    plant = Plant(robot, [Contact(rate=50.0, force=10.0, bodies="link4")])
    plant.set_state(HOME, np.zeros(6))
    plant.reset(np.random.default_rng(0))
    rt, hit = plant.runtimes[0], np.zeros(plant.model.nbody, bool)
    for _ in range(500):
        plant.data.xfrc_applied[:] = 0.0
        rt.before_substep(plant.model, plant.data)
        hit |= np.linalg.norm(plant.data.xfrc_applied, axis=1) > 0
        assert not plant.data.xfrc_applied[:, 3:].any()
    assert np.flatnonzero(hit).tolist() == [plant.model.body("link4").id]


def test_a_push_moves_the_arm(robot):
    """Frequent strong pushes change the trajectory of the unactuated arm."""
    free, pushed = Plant(robot), Plant(robot, [Contact(rate=20.0, force=200.0)])
    for p in (free, pushed):
        p.model.opt.gravity[:] = 0.0
        p.set_state(HOME, np.zeros(6))
        p.reset(np.random.default_rng(3))
        for _ in range(25):
            p.step(np.zeros(6), 10)
    np.testing.assert_array_equal(free.joint_state()[0], HOME)
    assert np.abs(pushed.joint_state()[0] - HOME).max() > 1e-3


def test_pushes_are_seeded(robot):
    """Same rng -> same pushes; a fixed ``seed`` repeats them whatever the rng."""
    free, fixed = Contact(rate=5.0), Contact(rate=5.0, seed=4)
    a, b, c = (_run_pushes(robot, free, 5.0, s)[1] for s in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(_run_pushes(robot, fixed, 5.0, 1)[1],
                                  _run_pushes(robot, fixed, 5.0, 2)[1])


def test_the_work_surface_stops_the_falling_arm(robot):
    """Under gravity, unpowered, the gripper comes to rest on the surface; without it, it falls past."""
    z_ee = []
    for surface in (True, False):
        plant = Plant(robot, [Contact(rate=0.0, surface=surface, surface_z=0.3)])
        assert plant.runtimes == ()
        plant.set_state(HOME, np.zeros(6))
        touched = False
        for _ in range(100):
            plant.step(np.zeros(6), 10)
            touched |= plant.data.ncon > 0  # only the surface can make contacts
        z_ee.append(plant.data.xpos[plant.model.body("ee").id, 2])
        assert touched == surface
    assert z_ee[0] > 0.3 and z_ee[1] < 0.3


@pytest.mark.parametrize("kwargs, match", [
    ({"rate": -1.0}, "rate"), ({"duration": 0.0}, "duration"), ({"bodies": "hand"}, "unknown body"),
    ({"location": "q1"}, "world"), ({"surface_hx": -0.1}, "surface_hx"),
])
def test_bad_contact_parameters_raise(robot, kwargs, match):
    """Out-of-range parameters or an unknown body raise ValueError naming the problem."""
    with pytest.raises(ValueError, match=match):
        Plant(robot, [Contact(**kwargs)])


def _hold_rollout(env_id: str, contact, seed: int, steps: int = 150) -> np.ndarray:
    """Body positions over ``steps`` steps of a gravity-holding open-loop controller."""
    import gymnasium as gym

    import simgap  # noqa: F401

    env = gym.make(env_id, contact=contact, max_episode_steps=10 * steps)
    base = env.unwrapped
    env.reset(seed=seed)
    d, idx = base.data, base.plant.qvel_idx
    effort = np.asarray(base.robot.effort, float)
    out = []
    for _ in range(steps):
        a = np.zeros(env.action_space.shape)
        if effort.size == idx.size:  # chain robots: hold the start against gravity
            a = np.clip(d.qfrc_bias[idx] / effort, -1, 1)
        env.step(a)
        out.append(d.xpos[1:].copy())
    env.close()
    return np.array(out)


@pytest.mark.parametrize("env_id", ["simgap/Arm6Reach-v0", "simgap/CraneAssembly-v0",
                                    "simgap/OmniDualArmCarry-v0"])
def test_default_pushes_visibly_disturb_every_env(env_id):
    """contact=True moves some body by more than 5 cm within 150 steps (seeds 0-4)."""
    devs = [np.abs(_hold_rollout(env_id, None, s) - _hold_rollout(env_id, True, s)).max()
            for s in range(5)]
    assert max(devs) > 0.05, devs
