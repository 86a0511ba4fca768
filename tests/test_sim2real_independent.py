"""The independent benchmark's generator, its yardstick and its runner (no diagnosis here)."""

from collections import Counter

import mujoco
import numpy as np
import pytest
from independent_cases import make_case

from simgap.sim2real.dataset import load, save
from simgap.sim2real.independent import Injected, draw_case, generate, nominal
from simgap.sim2real.independent.benchmark import run_independent, score, summarise
from simgap.sim2real.independent.cases import (
    CATEGORIES,
    NOMINAL_ERROR,
    OUT_OF_VOCABULARY,
    PAYLOAD_SHARE,
    PHYSICS_RATE,
    host_mass,
)
from simgap.sim2real.independent.plant import Machine, steady_wind_force
from simgap.sim2real.independent.yardstick import detectability, nominal_gap

REST = np.array([0, 0.3, 0.2, 0, 0, 0])


def _machine(*effects, **kw):
    case = make_case(*effects, **kw)
    plant = Machine(case, np.zeros(6), np.full(6, 0.5))
    plant.set_rest(REST)
    return plant


@pytest.mark.parametrize("qd_source,ee,links", [("tachometer", 1e-3, ()), ("diff", None, ()),
                                                ("diff_lp", 1e-3, ("q1", "q2"))])
def test_generated_file_passes_the_strict_reader(tmp_path, qd_source, ee, links):
    """A run round-trips through the writer and the strict reader; meta hides the truth."""
    ds = generate(make_case(qd_source=qd_source, ee_noise=ee, link_encoders=links, rate=500.0))
    back = load(save(ds, tmp_path / "run.npz"))
    assert back.robot == "arm6" and back.q.shape == (1500, 6)
    assert back.dt == pytest.approx(1 / 500.0)
    assert (back.ee is None) == (ee is None)
    assert (back.q_link is None) == (not links)
    if links:
        assert list(back.link_joints) == [0, 1]
    np.testing.assert_array_equal(back.u, ds.u)
    assert set(back.meta) == {"source", "robot_params"}


def test_differentiated_velocity_is_the_difference_of_the_recorded_positions():
    """With ``qd_source='diff'`` the file's qd is the backward difference of its q."""
    ds = generate(make_case(qd_source="diff", rate=1000.0))
    np.testing.assert_allclose(ds.qd[1:], np.diff(ds.q, axis=0) / ds.dt, atol=1e-9)


@pytest.mark.parametrize("law", ["frictionloss", "tanh", "stribeck"])
def test_joint_friction_raises_the_torque_needed(law):
    """Closed-loop tracking needs about ``coulomb`` (Stribeck: at least) more torque on q2."""
    coulomb = 40.0
    hidden = {"law": law, "speed_scale": 0.01, "breakaway": 1.6 * coulomb,
              "stribeck_speed": 0.05}
    clean = generate(make_case(seconds=4.0))
    rough = generate(make_case(Injected("joint_friction", "q2",
                                        {"coulomb": coulomb, "viscous": 0.0}, hidden),
                               seconds=4.0))
    moving = np.abs(rough.qd[:, 1]) > 0.05
    extra = np.mean((rough.u[moving, 1] - clean.u[moving, 1]) * np.sign(rough.qd[moving, 1]))
    assert 0.5 * coulomb < extra < 2.0 * coulomb


def test_payload_has_its_mass_offset_centre_and_full_inertia():
    """A payload body weighs ``mass`` and sits at its offset with a non-diagonal inertia."""
    inertia = [0.02, 0.03, 0.025, 0.004, -0.002, 0.001]
    plant = _machine(Injected("payload", "link4", {"mass": 3.0},
                              {"com": [0.05, 0.0, -0.03], "inertia": inertia}))
    m = plant.model
    nominal_mass = nominal("arm6").model().body_mass.sum()
    assert m.body_mass.sum() == pytest.approx(nominal_mass + 3.0)
    b = m.body("indep_payload_link4").id
    np.testing.assert_allclose(m.body_pos[b], [0.05, 0.0, -0.03])
    # a full inertia: its principal moments are not the diagonal's
    assert not np.allclose(np.sort(m.body_inertia[b]), np.sort(inertia[:3]))
    assert m.body_inertia[b].sum() == pytest.approx(sum(inertia[:3]))


def test_nominal_error_scales_the_plant_masses():
    """Each body's mass and inertia carry the case's relative error."""
    plant = _machine(mass_error={"link2": 0.04}, inertia_error={"link2": -0.03})
    ref = nominal("arm6").model()
    b = plant.model.body("link2").id
    assert plant.model.body_mass[b] == pytest.approx(1.04 * ref.body_mass[b])
    np.testing.assert_allclose(plant.model.body_inertia[b], 0.97 * ref.body_inertia[b])


def test_actuator_delay_holds_the_command_back():
    """A delayed joint feels a torque step only ``delay`` later, at any physics step."""
    plant = _machine(Injected("actuator_delay", "q6", {"delay": 0.01025}))
    u = np.zeros(6)
    plant.step(u, 1)
    u[5] = 2.0
    seen = []
    for _ in range(60):
        plant.step(u, 1)
        seen.append(plant.data.ctrl[plant.act[5]])
    assert np.flatnonzero(np.array(seen) > 1.0)[0] == round(0.01025 * PHYSICS_RATE)


def test_elastic_joint_encoder_reads_the_motor_side():
    """Under gravity the elastic q2's encoder leads the link by ``torque / stiffness``."""
    k = 2e4
    plant = _machine(Injected("joint_elasticity", "q2",
                              {"stiffness": k, "damping": 50.0, "rotor": 1.0}))
    enc, _, link, _ = plant.truth()
    hold = plant.data.qfrc_bias[plant.link_v[1]]
    assert abs(hold) > 10.0
    assert enc[1] - link[1] == pytest.approx(hold / k, rel=1e-6)


def test_backlash_passes_no_torque_inside_the_play():
    """A motor torque moves the backlash rotor but not the link until the play closes."""
    sides = []
    for torque in (0.0, 0.01):
        plant = _machine(Injected("backlash", "q6", {"width": 0.02},
                                  {"rotor": 0.005, "contact_hz": 250.0}))
        u = np.zeros(6)
        u[5] = torque
        plant.step(u, 200)
        sides.append((plant.truth()[0][5], plant.truth()[2][5]))
    (enc0, link0), (enc1, link1) = sides
    assert enc1 - enc0 > 1e-3
    assert abs(link1 - link0) < 1e-9


@pytest.mark.parametrize("effect", [
    Injected("torque_offset", "q2", {"offset": 30.0}),
    Injected("cogging", "q2", {"amplitude": 30.0, "cycles": 12}, {"phase": 0.5}),
    Injected("periodic_torque", "q2", {"amplitude": 30.0, "frequency": 2.0}, {"phase": 0.0}),
    Injected("counterbalance_spring", "q2", {"swing": 50.0}, {"centre_share": 0.0}),
])
def test_joint_torques_act_as_their_laws_say(effect):
    """The torque each effect adds on q2 at rest at the reference centre, against its law."""
    plant = _machine(effect)
    plant.data.qpos[plant.link_q[1]] = 0.3
    plant.time = 0.1
    plant._forces()
    got = plant.data.qfrc_applied[plant.link_v[1]]
    p = effect.params
    want = {"torque_offset": p.get("offset"),
            "cogging": p.get("amplitude", 0) * np.sin(p.get("cycles", 0) * 0.3 + 0.5),
            "periodic_torque": p.get("amplitude", 0) * np.sin(2 * np.pi * 2.0 * 0.1),
            "counterbalance_spring": -p.get("swing", 0) * 0.3 / 0.5}[effect.effect]
    assert got == pytest.approx(want)


def test_coupled_wrist_friction_acts_on_the_motor_speeds():
    """q6 feels the friction of motor 6 (speed qd5 + qd6); q5 that of both motors."""
    plant = _machine(Injected("coupled_friction", "q5", {"coulomb": 0.5, "viscous": 0.0},
                              {"pair": ["q5", "q6"], "speed_scale": 1e-4}))
    plant.data.qvel[plant.link_v[4]] = 1.0
    plant.data.qvel[plant.link_v[5]] = -2.0  # motor 6 turns at -1
    plant._forces()
    tau = plant.data.qfrc_applied[plant.link_v[[4, 5]]]
    np.testing.assert_allclose(tau, [-(0.5 - 0.5), 0.5], atol=1e-6)


def test_wind_blows_on_the_crane_with_its_steady_drag():
    """The crane's bodies feel the steady drag (gusts off) along the wind's heading."""
    eff = Injected("wind", "world", {"speed": 10.0}, {"heading": 0.3, "gust": 0.0,
                                                    "gust_tau": 2.0})
    case = make_case(eff, robot="crane")
    plant = Machine(case, np.zeros(3), np.ones(3))
    plant._forces()
    total = plant.data.xfrc_applied[:, :3].sum(axis=0)
    np.testing.assert_allclose(total, steady_wind_force(eff), rtol=1e-9)


def test_bad_rate_is_one_value_error():
    """A rate that does not divide the physics rate is refused."""
    with pytest.raises(ValueError, match="must divide"):
        generate(make_case(rate=300.0))


def test_yardstick_sees_a_strong_effect_and_not_the_noise():
    """A twin without the effect: a strong friction is detectable; the clean run itself is not."""
    clean = make_case(seconds=4.0, rate=500.0)
    rough = make_case(Injected("joint_friction", "q2", {"coulomb": 60.0, "viscous": 20.0},
                               {"law": "frictionloss"}), seconds=4.0, rate=500.0)
    g_rough, g_clean = nominal_gap(generate(rough)), nominal_gap(generate(clean))
    assert detectability(g_rough, g_clean) > 0.5
    assert nominal_gap(generate(clean)) == pytest.approx(g_clean, rel=1e-12)  # reproducible
    tiny = make_case(Injected("joint_friction", "q2", {"coulomb": 0.01, "viscous": 0.0},
                              {"law": "frictionloss"}), seconds=4.0, rate=500.0)
    assert detectability(nominal_gap(generate(tiny)), g_clean) < 0.05


def test_draw_case_is_deterministic_and_covers_the_benchmark():
    """Same index and seed give the same case; the draws span categories, robots, controllers."""
    assert draw_case(5, 1) == draw_case(5, 1)
    cases = [draw_case(i, 1) for i in range(300)]
    cats = Counter(c.category for c in cases)
    for cat, share in CATEGORIES.items():
        assert abs(cats[cat] / 300 - share) < 0.07
    assert {c.robot for c in cases} == {"arm6", "crane"}
    assert {c.controller for c in cases} == {"pd_gravity", "computed_torque", "pid", "mpc"}
    assert {c.noise for c in cases} == {"white", "coloured", "quantised"}
    oov = {e.effect for c in cases if c.category == "oov" for e in c.effects}
    assert oov == set(OUT_OF_VOCABULARY["arm6"])
    assert all(c.mass_error and max(abs(v) for v in c.mass_error.values()) <= 0.04
               for c in cases)
    assert any(c.link_encoders for c in cases)
    # a payload weighs more than the nominal mass error could hide, on its host body
    loads = [(c.robot, e) for c in cases for e in c.effects if e.effect == "payload"]
    assert loads
    for robot, e in loads:
        share = e.params["mass"] / host_mass(nominal(robot), e.location)
        assert PAYLOAD_SHARE[0] <= share <= PAYLOAD_SHARE[1]
        assert share > 3 * NOMINAL_ERROR * 0.99
    pair = next(c for c in cases if c.category == "pair")
    assert len(pair.effects) == 2 and pair.without(0).effects == pair.effects[1:]


def _fake_row(index, seed, seconds, out, cache):
    case = draw_case(index, seed, seconds)
    named = case.truth[0]
    out_ = {"effect": named[0] if case.category != "oov" else "unexplained",
            "location": named[1], "parameters": {}, "shrink": 0.9}
    return {"case": index, "seed": seed, "seconds": seconds, "robot": case.robot,
            "category": case.category, "n_effects": len(case.effects), "truth": "[]",
            "true_effect": named[0], "true_location": named[1],
            **score(case, out_, 0.002), "shrink": 0.9, "detect": "[]",
            "detectable": True, "rate": case.rate, "cpu_s": 1.0, "top3": ""}


def test_runner_is_resumable_and_summarises(tmp_path):
    """A rerun keeps the finished cases; the summary holds the targets table."""
    calls = []

    def runner(index, seed, seconds, out_dir=None, cache=None):
        calls.append(index)
        return _fake_row(index, seed, seconds, out_dir, cache)

    import simgap.sim2real.independent.benchmark as bench

    old = bench.run_case
    bench.run_case = runner
    try:
        run_independent(4, 3, tmp_path, seconds=2.0)
        run_independent(6, 3, tmp_path, seconds=2.0)
    finally:
        bench.run_case = old
    assert calls == [0, 1, 2, 3, 4, 5]
    text = (tmp_path / "independent.md").read_text()
    assert "rerun it to resume" not in text and "| target" in text
    assert "effect named, detectable single effects" in summarise(
        [_fake_row(i, 3, 2.0, None, None) for i in range(6)])


def test_score_names_a_pair_only_when_both_effects_are_found():
    """A pair scores ``both_ok`` on its two effects at their locations (ee and link6 equal)."""
    case = next(c for c in (draw_case(i, 2) for i in range(200)) if c.category == "pair")
    (e1, l1), (e2, l2) = case.truth
    both = {"effect": e1, "location": l1, "parameters": {},
            "two_effect": {"effects": [{"effect": e1, "location": l1},
                                       {"effect": e2, "location": l2}]}}
    assert score(case, both, 0.002)["both_ok"] is True
    one = {"effect": e1, "location": l1, "parameters": {}}
    row = score(case, one, 0.002)
    assert row["both_ok"] is False and row["one_ok"] is True


def test_plant_model_edits_compile_for_every_effect():
    """Every vocabulary and out-of-vocabulary effect of a random draw builds its plant."""
    for i in range(120):
        case = draw_case(i, 4, seconds=1.0)
        plant = Machine(case, np.zeros(len(nominal(case.robot).joint_names)),
                        np.ones(len(nominal(case.robot).joint_names)))
        assert isinstance(plant.model, mujoco.MjModel)
