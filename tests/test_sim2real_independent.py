"""The independent data generator and its runner (no diagnosis is run here)."""

import numpy as np
import pytest
from independent_cases import make_case

from simgap.sim2real.dataset import load, save
from simgap.sim2real.independent import (
    PHYSICS_RATE,
    _Machine,
    bias_observable,
    draw_case,
    generate,
    nominal,
)
from simgap.sim2real.independent_check import read_rows, run_independent, score, summarise

_case = make_case


@pytest.mark.parametrize("qd_source,ee", [("sensor", "noisy"), ("diff", "none"),
                                          ("diff_lp", "noisy")])
def test_generated_file_passes_the_strict_reader(tmp_path, qd_source, ee):
    """A generated run round-trips through the contract's writer and strict reader."""
    ds = generate(_case(qd_source=qd_source, ee=ee, rate=500.0))
    back = load(save(ds, tmp_path / "run.npz"))
    assert back.robot == "arm6" and back.q.shape == (1500, 6)
    assert back.dt == pytest.approx(1 / 500.0)
    assert (back.ee is None) == (ee == "none")
    np.testing.assert_array_equal(back.u, ds.u)


def test_differentiated_velocity_is_the_difference_of_the_recorded_positions():
    """With ``qd_source='diff'`` the file's qd is the backward difference of its q."""
    ds = generate(_case(qd_source="diff", rate=1000.0))
    np.testing.assert_allclose(ds.qd[1:], np.diff(ds.q, axis=0) / ds.dt, atol=1e-9)


def test_joint_friction_raises_the_torque_needed():
    """Closed-loop tracking needs about ``coulomb`` more torque along the motion on q2."""
    coulomb = 40.0
    clean = generate(_case(seconds=4.0))
    for impl in ("frictionloss", "tanh"):
        rough = generate(_case(seconds=4.0, effect="joint_friction", location="q2",
                               params={"coulomb": coulomb, "viscous": 0.0},
                               hidden={"model": impl}))
        moving = np.abs(rough.qd[:, 1]) > 0.05
        extra = np.mean((rough.u[moving, 1] - clean.u[moving, 1]) * np.sign(rough.qd[moving, 1]))
        assert 0.5 * coulomb < extra < 1.5 * coulomb, impl


def test_payload_adds_its_mass_to_the_model():
    """A payload case's plant weighs ``mass`` more than the nominal model."""
    case = _case(effect="payload", location="link4", params={"mass": 3.0})
    plant = _Machine(nominal("arm6"), case)
    assert plant.model.body_mass.sum() == pytest.approx(nominal("arm6").model().body_mass.sum()
                                                        + 3.0)


def test_actuator_delay_holds_the_command_back():
    """A delayed joint feels a torque step only ``delay`` later (physics steps)."""
    case = _case(effect="actuator_delay", location="q6", params={"delay": 0.01})
    plant = _Machine(nominal("arm6"), case)
    plant.set_rest(np.array([0, 0.3, 0.2, 0, 0, 0]))
    u = np.zeros(6)
    plant.step(u, 1)
    u[5] = 2.0
    seen = []
    for _ in range(60):
        plant.step(u, 1)
        seen.append(plant.data.ctrl[plant.act[5]])
    assert np.flatnonzero(np.array(seen) > 1.0)[0] == int(0.01 * PHYSICS_RATE)


def test_elastic_joint_encoder_reads_the_motor_side():
    """Under gravity the elastic q2's encoder leads the link by ``torque / stiffness``."""
    k = 2e4
    case = _case(effect="joint_elasticity", location="q2",
                 params={"stiffness": k, "damping": 50.0, "rotor": 1.0})
    plant = _Machine(nominal("arm6"), case)
    q = np.array([0, 0.3, 0.2, 0, 0, 0])
    plant.set_rest(q)
    enc, _, _ = plant.truth()
    link = plant.data.qpos[plant.link_q]
    hold = plant.data.qfrc_bias[plant.link_v[1]]
    assert abs(hold) > 10.0
    assert enc[1] - link[1] == pytest.approx(hold / k, rel=1e-6)


def test_backlash_passes_no_torque_inside_the_play():
    """A motor torque moves the backlash rotor but not the link until the play closes."""
    case = _case(effect="backlash", location="q6", params={"width": 0.02},
                 hidden={"rotor": 0.005, "contact_hz": 250.0})
    sides = []
    for torque in (0.0, 0.01):
        plant = _Machine(nominal("arm6"), case)
        plant.set_rest(np.array([0, 0.3, 0.2, 0, 0, 0]))
        u = np.zeros(6)
        u[5] = torque
        plant.step(u, 200)
        sides.append((plant.truth()[0][5], plant.data.qpos[plant.link_q[5]]))
    (enc0, link0), (enc1, link1) = sides
    assert enc1 - enc0 > 1e-3
    assert abs(link1 - link0) < 1e-9


def test_q6_bias_of_arm6_is_flagged_unobservable():
    """arm6's q6 angle changes neither dynamics nor ``ee``; q2's does."""
    arm6 = nominal("arm6")
    assert not bias_observable(arm6, "q6") and bias_observable(arm6, "q2")


def test_bad_rate_is_one_value_error():
    """A rate that does not divide the physics rate is refused."""
    with pytest.raises(ValueError, match="must divide"):
        generate(_case(rate=300.0))


def test_draw_case_is_deterministic_and_covers_variants():
    """Same index and seed give the same case; the draws vary robot, effect and sensing."""
    assert draw_case(5, 1) == draw_case(5, 1)
    cases = [draw_case(k, 0) for k in range(40)]
    assert {c.qd_source for c in cases} == {"sensor", "diff", "diff_lp"}
    assert {c.robot for c in cases} == {"arm6", "crane"}
    assert "joint_elasticity" in {c.effect for c in cases}


def test_score_counts_equivalent_bodies_and_one_sample_delay():
    """``link6`` is the end effector; a delay one sample off is still correct."""
    pay = _case(effect="payload", location="link6", params={"mass": 2.0})
    row = score(pay, {"effect": "payload", "location": "ee", "parameters": {"mass": 2.2}},
                0.002)
    assert row["location_ok"] and row["param_ok"]
    delay = _case(effect="actuator_delay", location="q2", params={"delay": 0.0123})
    row = score(delay, {"effect": "actuator_delay", "location": "q2",
                        "parameters": {"delay": 0.016}}, 0.004)
    assert row["location_ok"] and row["param_ok"] is True
    row = score(delay, {"effect": "joint_friction", "location": "q2", "parameters": {}}, 0.004)
    assert not row["effect_ok"] and not row["location_ok"]


def _fake_runner(calls):
    def run(index, seed, seconds, out):
        calls.append(index)
        case = _case(effect="sensor_bias", location="q1", params={"bias": 0.01})
        out_ = {"effect": "sensor_bias", "location": "q1", "parameters": {"bias": 0.0101}}
        return {"case": index, "seed": seed, "seconds": seconds, "robot": "arm6",
                "true_effect": case.effect, "true_location": case.location, "truth": "{}",
                "n_effects": 1, "rate": 250.0, "qd_source": "diff", "ee": "none",
                "controller": "pid_chirp", "friction_model": "", "observable": True, **score(case, out_, 0.004),
                "parameters": "{}", "gap_before": 1.0, "gap_after": 0.1, "shrink": 0.9,
                "cpu_s": 0.0, "top3": "", "notes": ""}
    return run


def test_resume_skips_done_cases(tmp_path):
    """A rerun with more cases only runs the new ones and keeps the old rows."""
    calls: list[int] = []
    run_independent(3, 7, tmp_path, seconds=20.0, runner=_fake_runner(calls))
    assert calls == [0, 1, 2]
    text = run_independent(5, 7, tmp_path, seconds=20.0, runner=_fake_runner(calls))
    assert calls == [0, 1, 2, 3, 4]
    assert [r["case"] for r in read_rows(tmp_path / "independent.csv", 7, 20.0)] == list(range(5))
    assert "sensor_bias" in text and (tmp_path / "independent.md").exists()


def test_summary_scales_cpu_to_the_budget_unit():
    """CPU is also reported per 10 000 samples (20 s at 500 Hz): 2 s on a 250 Hz run of 20 s
    (5000 samples) counts 4 s, 6 s on a 1 kHz run counts 3 s."""
    run = _fake_runner([])
    rows = [run(0, 0, 20.0, None), run(1, 0, 20.0, None)]
    rows[0]["cpu_s"], rows[1]["cpu_s"], rows[1]["rate"] = 2.0, 6.0, 1000.0
    text = summarise(rows)
    assert "median 4.0 s, max 6.0 s;" in text
    assert "median 3.5 s, max 4.0 s" in text
