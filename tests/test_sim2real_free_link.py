"""A motor-side joint's free link motion: what it explains is taken off before a second effect."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import simgap
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.recorder import record
from simgap.sim2real.signals import forward_kinematics, free_link, prepare

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


@pytest.fixture(scope="module")
def clean_sig(arm6):
    ds = record(arm6, (), seconds=4.0, seed=5, **NOISE)
    return prepare(ds, NominalModel(arm6))


def test_link_motion_off_its_encoder_is_taken_off_the_residual(clean_sig) -> None:
    """Forces of a link 2 mrad off its encoder, rattling 100 rad/s^2 off it, are projected out.

    The link's true motion is made up (a position, velocity and acceleration error on q2
    that the nominal model at the encoder's reading does not know) plus a transmission
    torque on q2 itself; a payload's forces are not all in that span.
    """
    sig, j = clean_sig, 1
    nm = sig.nominal
    rng = np.random.default_rng(0)
    rows = sig.q.shape[0]
    dq, dqd, dqdd = (s * rng.standard_normal(rows) for s in (2e-3, 0.3, 100.0))
    link = [x.copy() for x in (sig.q, sig.qd, sig.a)]
    for x, d in zip(link, (dq, dqd, dqdd), strict=True):
        x[:, j] += d
    extra = nm.inverse_dynamics(*link) - nm.inverse_dynamics(sig.q, sig.qd, sig.a)
    extra[:, j] += 50.0 * rng.standard_normal(rows)
    free = free_link(sig, "q2")
    left = free.project(extra) / sig.scale
    # what is left is second order in the 2 mrad position error
    assert np.linalg.norm(left) < 1e-4 * np.linalg.norm(extra / sig.scale)
    payload = nm.payload_regressor("link5", sig.q, sig.qd, sig.a)
    assert np.linalg.norm(free.project(payload) / sig.scale) > 0.1 * np.linalg.norm(
        payload / sig.scale)
    # the projection is one: applied twice it changes nothing more
    once = free.project(payload)
    np.testing.assert_allclose(free.project(once), once, atol=1e-9 * np.abs(once).max())


def test_link_angle_off_its_encoder_is_taken_off_the_kinematic_residual(clean_sig) -> None:
    """The end effector moved by q2's link angle (not its encoder) leaves ``ee_res`` unchanged."""
    sig = clean_sig
    rng = np.random.default_rng(1)
    q = sig.dataset.q.copy()
    q[:, 1] += 5e-3 * np.sin(np.linspace(0.0, 40.0, q.shape[0])) + 1e-3 * rng.standard_normal(
        q.shape[0])
    moved = dataclasses.replace(sig, ee=sig.ee + forward_kinematics(sig.nominal, q)
                                - forward_kinematics(sig.nominal, sig.dataset.q))
    shift = np.sqrt(np.mean((moved.ee - sig.ee) ** 2))
    before = free_link(sig, "q2").ee_res
    after = free_link(moved, "q2").ee_res
    assert np.sqrt(np.mean((after - before) ** 2)) < 0.01 * shift
    # and an offset on q3 (the slide) is still seen on it
    q3 = sig.dataset.q.copy()
    q3[:, 2] += 5e-3
    off = dataclasses.replace(sig, ee=sig.ee + forward_kinematics(sig.nominal, q3)
                              - forward_kinematics(sig.nominal, sig.dataset.q))
    seen = free_link(off, "q2").ee_res - before
    assert np.sqrt(np.mean(seen**2)) > 0.5 * 5e-3 / np.sqrt(3)
