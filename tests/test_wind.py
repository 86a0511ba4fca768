"""Wind: quadratic drag from link geometry, Dryden turbulence statistics, seeding."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import Plant, Wind
from simgap.models.effects.wind import DrydenTurbulence, drag_forces, mil_low_altitude

HOME = np.array([0.0, 0.3, 0.1, 0.6, 0.0, 0.0])
RHO, CD, CD_SPHERE = 1.225, 1.2, 0.47


@pytest.fixture(scope="module")
def robot():
    return load_robot("arm6")


def _autocorr(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.mean(x[:-lag] * x[lag:]) / np.mean(x * x))


def test_drag_on_a_capsule_across_and_along_the_flow():
    """Across the axis: 1/2 rho (cd 2 r l + cd_s pi r^2) v^2; along it only the caps' term."""
    r, length, v = 0.05, 0.3, 7.0
    axis = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    v_rel = np.array([[v, 0.0, 0.0], [0.0, 0.0, -v]])
    f = drag_forces(v_rel, axis, np.full(2, r), np.full(2, length), RHO, CD, CD_SPHERE)
    across = 0.5 * RHO * (CD * 2 * r * length + CD_SPHERE * np.pi * r**2) * v**2
    along = 0.5 * RHO * CD_SPHERE * np.pi * r**2 * v**2
    np.testing.assert_allclose(f, [[across, 0, 0], [0, 0, -along]], rtol=1e-12)


def test_wind_force_on_the_resting_arm_is_the_drag_of_its_geoms(robot):
    """Steady wind on the arm at rest: xfrc_applied sums to the drag of every link geom, downwind."""
    u = 10.0
    plant = Plant(robot, [Wind(speed=u, turbulence=0.0, direction=np.pi / 2)])
    plant.set_state(HOME, np.zeros(6))
    m, d = plant.model, plant.data
    plant.runtimes[0].before_substep(m, d)
    expected = np.zeros(3)
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == 0 or m.geom_contype[g] == 0:
            continue
        r = m.geom_size[g, 0]
        capsule = m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
        length = 2 * m.geom_size[g, 1] if capsule else 0.0
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        v = np.array([0.0, u, 0.0])
        v_n = v - (v @ axis) * axis
        expected += 0.5 * RHO * (CD * 2 * r * length * np.linalg.norm(v_n) * v_n
                                 + CD_SPHERE * np.pi * r**2 * u * v)
    total = d.xfrc_applied[:, :3].sum(axis=0)
    np.testing.assert_allclose(total, expected, rtol=1e-10, atol=1e-12)
    assert total[1] > 1.0 and abs(total[0]) < 1e-9


def test_drag_uses_the_velocity_relative_to_the_moving_link(robot):
    """With the arm turning, each geom's drag is computed from wind minus its own velocity."""
    plant = Plant(robot, [Wind(speed=4.0, turbulence=0.0)])
    plant.set_state(HOME, np.array([3.0, -1.0, 0.5, 2.0, 1.0, -2.0]))
    m, d = plant.model, plant.data
    rt = plant.runtimes[0]
    rt.before_substep(m, d)
    for k, g in enumerate(rt.geoms):
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, int(g), vel, 0)
        v_rel = np.array([4.0, 0.0, 0.0]) - vel[3:]
        axis = d.geom_xmat[g].reshape(3, 3)[None, :, 2]
        f = drag_forces(v_rel[None], axis, rt.radius[k:k + 1], rt.length[k:k + 1],
                        RHO, CD, CD_SPHERE)
        np.testing.assert_allclose(rt.last_force[k], f[0], rtol=1e-9, atol=1e-12)


def test_wind_pushes_the_arm_downwind(robot):
    """In zero gravity a steady +y wind moves the end effector towards +y... and a -y wind back."""
    ee = []
    for direction in (np.pi / 2, -np.pi / 2):
        plant = Plant(robot, [Wind(speed=20.0, turbulence=0.0, direction=direction)])
        plant.model.opt.gravity[:] = 0.0
        plant.set_state(HOME, np.zeros(6))
        y0 = plant.data.xpos[plant.model.body("ee").id, 1]
        for _ in range(50):
            plant.step(np.zeros(6), 10)
        ee.append(plant.data.xpos[plant.model.body("ee").id, 1] - y0)
    assert ee[0] > 1e-3 and ee[1] < -1e-3


def test_force_mode_applies_the_given_total_force(robot):
    """``force=`` spreads exactly that total (steady, speed 0) force over the links, along the wind."""
    plant = Plant(robot, [Wind(speed=0.0, force=30.0, direction=np.pi)])
    plant.set_state(HOME, np.zeros(6))
    plant.runtimes[0].before_substep(plant.model, plant.data)
    np.testing.assert_allclose(plant.data.xfrc_applied[:, :3].sum(axis=0), [-30, 0, 0],
                               atol=1e-9)


def test_mil_f_8785c_low_altitude_values_at_ten_feet():
    """At 10 ft: L_u = L_v = 10/0.18523^1.2 ft = 23.05 m, L_w = 3.048 m, sigma_w/sigma_u = 0.509."""
    lengths, w_ratio = mil_low_altitude(1.0)  # below 10 ft: clamped
    np.testing.assert_allclose(lengths, [23.05, 23.05, 3.048], rtol=2e-3)
    assert w_ratio == pytest.approx(0.509, rel=2e-3)


def test_dryden_noise_has_the_right_variance_and_correlation_time():
    """sigma^2, and autocorrelation exp(-1) (u) and exp(-1)/2 (v, w) at one time constant."""
    sigma, tau, dt = np.array([1.5, 1.0, 0.5]), np.array([1.0, 1.0, 0.4]), 0.05
    gen = DrydenTurbulence(sigma, tau, dt)
    gen.reset(np.random.default_rng(1))
    x = gen.sample(120_000)  # 6000 s: 6000 and 15000 time constants
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.05)
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=0.1 * sigma.max())
    lags = np.round(tau / dt).astype(int)
    rho = [_autocorr(x[:, i], lags[i]) for i in range(3)]
    np.testing.assert_allclose(rho, [np.exp(-1), 0.5 * np.exp(-1), 0.5 * np.exp(-1)], atol=0.04)
    # and nearly uncorrelated after many time constants
    assert abs(_autocorr(x[:, 0], 10 * lags[0])) < 0.1


def test_wind_turbulence_intensity_scales_with_mean_speed(robot):
    """The Wind effect's u gusts have std ``turbulence * speed`` and ``tau_u = L_u / speed``."""
    wind = Wind(speed=10.0, turbulence=0.2)
    gen = wind.turbulence_model(dt=0.1)
    lengths, w_ratio = mil_low_altitude(wind.height)
    np.testing.assert_allclose(-1.0 / np.log(gen.ad[0, 0]) * 0.1, lengths[0] / 10.0, rtol=1e-9)
    stationary_var = (gen.c @ gen.stationary) ** 2
    np.testing.assert_allclose(stationary_var.sum(axis=1), [4.0, 4.0, 4.0 * w_ratio**2],
                               rtol=1e-9)


def test_wind_gusts_are_seeded(robot):
    """Same rng -> same gusts; a fixed ``seed`` repeats the gusts whatever the rng."""
    def gusts(wind: Wind, rng_seed: int) -> np.ndarray:
        plant = Plant(robot, [wind])
        plant.set_state(HOME, np.zeros(6))
        plant.reset(np.random.default_rng(rng_seed))
        rt = plant.runtimes[0]
        out = []
        for _ in range(20):
            rt.before_substep(plant.model, plant.data)
            out.append(rt.gust.copy())
        return np.array(out)

    free, fixed = Wind(speed=8.0), Wind(speed=8.0, seed=11)
    np.testing.assert_array_equal(gusts(free, 1), gusts(free, 1))
    assert not np.array_equal(gusts(free, 1), gusts(free, 2))
    np.testing.assert_array_equal(gusts(fixed, 1), gusts(fixed, 2))


def test_no_wind_means_no_runtime(robot):
    """Zero speed and zero force add nothing to the plant."""
    assert Plant(robot, [Wind(speed=0.0)]).runtimes == ()


@pytest.mark.parametrize("kwargs", [{"speed": -1.0}, {"turbulence": -0.1}, {"location": "ee"},
                                    {"force": float("inf")}])
def test_bad_wind_parameters_raise(robot, kwargs):
    """Negative or non-finite magnitudes, or a location other than world, raise ValueError."""
    with pytest.raises(ValueError):
        Plant(robot, [Wind(**kwargs)])


def test_wind_true_is_the_default_wind():
    """``wind=True`` resolves to ``Wind()`` (5 m/s, turbulence 0.2); ``False`` is rejected."""
    import pytest

    import simgap
    from simgap.models.effects.registry import resolve
    from simgap.models.effects.wind import Wind

    robot = simgap.load_robot("arm6")
    assert resolve(robot, wind=True) == (Wind(),)
    with pytest.raises(ValueError, match="wind"):
        resolve(robot, wind=False)
