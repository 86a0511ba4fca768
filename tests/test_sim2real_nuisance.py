"""The nominal model's inertial tolerance: the regressor, the nuisance and the tolerance test."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import simgap
from simgap.models.rnea import build_recursive, build_regressor, inertial_parameters
from simgap.sim2real import fit
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.nuisance import linear_fit, nuisance_design, null_fit
from simgap.sim2real.recorder import record
from simgap.sim2real.signals import prepare

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}


@pytest.mark.parametrize(("name", "params"), [("arm6", {}), ("crane", {"pcd": 0}),
                                              ("kr300", {})])
def test_regressor_times_the_inertial_parameters_is_the_rigid_body_dynamics(name, params):
    """``Y(q, qd, qdd) pi`` equals the recursive inverse dynamics less armature and passive forces."""
    robot = simgap.load_robot(name, **params)
    y, frames = build_regressor(robot.chain)
    pi = np.concatenate([inertial_parameters(f) for f in robot.chain.frames])
    rec = build_recursive(robot.chain)
    joints = robot.chain.joints
    arm = np.array([j.armature for j in joints])
    k = np.array([j.stiffness for j in joints])
    d = np.array([j.damping for j in joints])
    ref = np.array([j.springref for j in joints])
    lo, hi = robot.chain.limits()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, qd, qdd = rng.uniform(lo, hi), rng.normal(size=len(joints)), rng.normal(size=len(joints))
        tau = (np.asarray(rec.inverse_dynamics(q, qd, qdd)).ravel() - arm * qdd
               - k * (q - ref) - d * qd)
        np.testing.assert_allclose(np.asarray(y(q, qd, qdd)) @ pi, tau, rtol=1e-10,
                                   atol=1e-9 * np.abs(tau).max())
    assert len(frames) == len(robot.chain.frames)


@pytest.fixture(scope="module")
def arm6():
    return simgap.load_robot("arm6")


def _heavier(robot, body: str, factor: float):
    """``robot`` with ``body``'s mass scaled (a nominal-model error of that size)."""
    p = robot.params
    key = {"link4": "m4", "link5": "m5", "link6": "m6"}[body]
    return simgap.load_robot("arm6", **{key: getattr(p, key) * factor})


def test_a_payload_inside_the_mass_tolerance_does_not_stand_out(arm6):
    """A plant 3 % heavier on link4 (within the tolerance) fits a small payload the test rejects;
    one 20 % heavier stands out, and the fitted mass is that 20 %."""
    sig_small = prepare(record(_heavier(arm6, "link4", 1.03), (), seconds=8.0, seed=3,
                               **NOISE), NominalModel(arm6))
    small = fit.fit_payload(sig_small, sig_small.ef, Candidate("payload", "link4"))
    assert small.test["p"] > 1e-3
    sig_big = prepare(record(_heavier(arm6, "link4", 1.2), (), seconds=8.0, seed=3, **NOISE),
                      NominalModel(arm6))
    big = fit.fit_payload(sig_big, sig_big.ef, Candidate("payload", "link4"))
    assert big.test["p"] < 1e-6
    assert big.parameters["mass"] == pytest.approx(0.2 * arm6.params.m4, rel=0.1)
    lo, hi = big.intervals["mass"]
    assert lo < big.parameters["mass"] < hi


def test_friction_is_judged_against_the_noise_alone(arm6):
    """A friction no inertial error resembles is significant; on a clean run it is not."""
    sig = prepare(record(arm6, ("joint_friction:q2:coulomb=20,viscous=10",), seconds=8.0,
                         seed=3, **NOISE), NominalModel(arm6))
    f = fit.fit_friction(sig, sig.ef, "q2")
    assert f.test["p"] < 1e-5
    assert f.parameters["coulomb"] == pytest.approx(20, rel=0.1)
    clean = prepare(record(arm6, (), seconds=8.0, seed=3, **NOISE), NominalModel(arm6))
    assert fit.fit_friction(clean, clean.ef, "q2").test["p"] > 1e-3


def test_nuisance_columns_are_mass_and_inertia_scales_of_each_massed_body(arm6):
    """Two columns per body with mass, a timing column per joint (its state) and one for the
    commands; the null fit explains a mass error."""
    heavy = simgap.load_robot("arm6", m2=arm6.params.m2 * 1.03, m3=arm6.params.m3 * 0.97)
    sig = prepare(record(heavy, (), seconds=8.0, seed=4, **NOISE), NominalModel(arm6))
    design, prior, labels = nuisance_design(sig)
    massed = [f.name for f in arm6.chain.frames if f.mass > 0]
    assert labels == ([f"{b}.{w}" for b in massed for w in ("mass", "inertia")]
                      + [f"{j}.timing" for j in arm6.joint_names]
                      + ["command_timing"])
    assert design.shape == (sig.ef.shape[0], sig.n, len(labels))
    k, n = 2 * len(massed), sig.n
    assert np.all(prior[:k] == sig.cfg.inertial_tolerance)
    assert np.all(prior[k:k + n] == sig.cfg.timing_tolerance_samples * sig.dt)
    assert prior[k + n:].tolist() == [sig.cfg.command_timing_samples * sig.dt]
    clean = prepare(record(arm6, (), seconds=8.0, seed=4, **NOISE), NominalModel(arm6))
    w, tr = 1.0 / sig.scale, sig.train

    def energy(x):
        return np.sum((x[tr] * w) ** 2)

    # the mass error stands above the noise; what the null model leaves is the noise
    assert energy(sig.ef) > 1.1 * energy(clean.ef)
    assert energy(sig.ef - null_fit(sig)) < 1.02 * energy(clean.ef)


def test_linear_fit_without_nuisance_is_plain_least_squares(arm6):
    """``with_nuisance=False`` returns the ordinary least-squares estimate."""
    sig = prepare(record(arm6, ("torque_offset:q2:offset=30",), seconds=6.0, seed=2, **NOISE),
                  NominalModel(arm6))
    x = np.zeros((*sig.ef.shape, 1))
    x[:, 1, 0] = -1.0
    lin = linear_fit(sig, x, sig.ef, sig.train, with_nuisance=False)
    want = -np.mean(sig.ef[sig.train, 1])
    assert lin.theta[0] == pytest.approx(want, rel=1e-9)
    assert lin.theta[0] == pytest.approx(30.0, rel=0.05)
    cfg = dataclasses.replace(sig.cfg, inertial_tolerance=0.5)
    assert cfg.inertial_tolerance == 0.5


def test_a_bound_is_applied_after_the_prior_not_before():
    """A payload on a body whose own mass is a nuisance column (arm6's centres of mass sit at
    the body origins, so the two columns are the same), in an MPC-controlled run: the mass
    is bounded at zero, and the bounded fit equals the unbounded one where that is positive
    (the prior decides the split with the nuisance, not a solve without it, which put this
    payload below zero and so at zero)."""
    from independent_cases import make_case

    from simgap.sim2real.independent import Injected, generate, nominal

    errors = {"link1": -0.003, "link2": 0.039, "link3": -0.011, "link4": 0.006,
              "link5": -0.034, "link6": 0.035}
    case = make_case(Injected("payload", "link5", {"mass": 4.2},
                              {"com": [-0.0045, -0.0195, -0.0092],
                               "inertia": [0.0082, 0.0083, 0.0084, 0.0, 0.0, -0.00016]}),
                     seconds=8.0, controller="mpc", reference="chirp", bandwidth=1.6,
                     qd_source="diff", noise_q=2.8e-5, mass_error=errors,
                     inertia_error=dict.fromkeys(errors, 0.0))
    sig = prepare(generate(case), NominalModel(nominal("arm6")))
    i = sig.nominal.frames.index("link5")
    y = sig.nominal.regressor(sig.q, sig.qd, sig.a)[:, :, 10 * i:10 * i + 4]
    x = np.stack([sig.signature(y[:, :, k]) for k in range(4)], axis=2)
    free = linear_fit(sig, x, sig.ef, sig.train)
    bounded = linear_fit(sig, x, sig.ef, sig.train, nonneg=np.array([True, False, False, False]))
    assert free.theta[0] > 0
    np.testing.assert_allclose(bounded.theta, free.theta, rtol=1e-9)
    # the payload and link5's own -3.4 % (0.7 kg) error sit at one point: the prior splits
    # them, so the fit lies between their sum (3.5 kg) and the payload alone (4.2 kg)
    mass = fit.fit_payload(sig, sig.ef, Candidate("payload", "link5")).parameters["mass"]
    for m in (bounded.theta[0], mass):
        assert 0.95 * 3.5 < m < 1.05 * 4.2


def test_a_command_held_over_the_sample_is_part_of_the_null_model():
    """Velocities from differences of ``q`` put the accelerations half a sample before the
    zero-order-held command: on a noise-free run of the exact model (the independent
    generator's plant, a PID loop at 1 kHz) that alone is most of the residual, and the one
    command-timing column takes it (the per-joint state-timing columns do not); a development
    run with the plant's mass errors was named a payload without them."""
    from independent_cases import make_case

    from simgap.sim2real.independent import generate

    case = make_case(rate=1000.0, controller="pid", reference="multisine", noise_q=0.0,
                     quantum_q=1e-12, noise_qd=0.0, qd_source="diff", seconds=4.0)
    sig = prepare(generate(case), NominalModel(simgap.load_robot("arm6")))
    design, _, labels = nuisance_design(sig)
    tr, w = sig.train, 1.0 / sig.scale

    def left(cols: list[int]) -> float:
        a = (design[tr][:, :, cols] * w[None, :, None]).reshape(-1, len(cols))
        b = (sig.ef[tr] * w).ravel()
        sol = np.linalg.lstsq(a, b, rcond=None)[0]
        return float(np.sum((b - a @ sol) ** 2) / np.sum(b**2))

    state = [i for i, lab in enumerate(labels) if lab.endswith(".timing")]
    command = [labels.index("command_timing")]
    assert left(state) > 0.2
    assert left(command) < 0.05


def test_the_bounded_solve_meets_the_optimality_conditions():
    """Bounded least squares: the gradient vanishes on free entries and points out of the box
    at the held ones (KKT), on random problems with some bounds active."""
    from simgap.sim2real.nuisance import _bounded_solve

    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.normal(size=(30, 6))
        a[:, 1] = a[:, 0] + 1e-3 * rng.normal(size=30)  # two nearly collinear columns
        m, rhs = a.T @ a, a.T @ rng.normal(size=30) * 5
        lo, hi = np.r_[0.0, -np.inf, -0.5 * np.ones(4)], np.r_[np.inf, np.inf, 0.5 * np.ones(4)]
        x, free = _bounded_solve(m, rhs, lo, hi)
        g = m @ x - rhs
        assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        np.testing.assert_allclose(g[free], 0.0, atol=1e-8 * np.abs(rhs).max())
        assert np.all(g[~free & np.isclose(x, lo)] >= -1e-8 * np.abs(rhs).max())
        assert np.all(g[~free & np.isclose(x, hi)] <= 1e-8 * np.abs(rhs).max())


@pytest.mark.parametrize(("controller", "qd_source"), [("computed_torque", "diff_lp"),
                                                       ("pd_gravity", "tachometer")])
def test_a_dead_time_beyond_the_command_timing_tolerance_is_found(controller, qd_source):
    """A 2.5-sample dead time on every joint is the command-timing column's direction: in the
    delay's test that column takes at most its physical range (a sample) and the delay
    stands out (an unbounded prior, weighed by the residual the delay itself lowered, took
    it under computed torque: p = 0.38)."""
    from independent_cases import make_case

    from simgap.sim2real.independent import Injected, generate

    rate, samples = 250.0, 2.5
    case = make_case(Injected("actuator_delay", "all", {"delay": samples / rate}), rate=rate,
                     controller=controller, qd_source=qd_source, seconds=6.0,
                     reference="multisine")
    sig = prepare(generate(case), NominalModel(simgap.load_robot("arm6")))
    f = fit.fit_delay(sig, sig.ef, "all")
    assert f.test["p"] < sig.cfg.alpha
    # (its split with the sampling convention, collinear to first order, is the bound's)
    assert abs(f.parameters["delay"] * rate - samples) < sig.cfg.command_timing_bound_samples
