"""``link_elasticity``: the crane's last link as the flexible beam, and the Plant hook it uses."""

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.crane.beam import beam_substeps, bending_frequencies
from simgap.models.effects import LinkElasticity, Payload, Plant, parse_spec, to_spec


@pytest.fixture(scope="module")
def crane():
    return load_robot("crane", pcd=1)


def _beam_compliance(plant: Plant) -> float:
    """Static vertical tip compliance ``sum (L - x_i)^2 / k_i`` of the plant's beam hinges, m/N."""
    p = plant.plant_robot.params
    seg = p.link_length / p.flexible_segments
    x = (np.arange(p.flexible_segments) + 0.5) * seg
    k = np.array([plant.model.joint(f"beam{i + 1}_v").stiffness[0]
                  for i in range(p.flexible_segments)])
    return float(np.sum((p.link_length - x) ** 2 / k))


def test_defaults_are_the_seed_models_hinge_and_change_nothing(crane):
    """Default parameters equal the k=1 model's alpha, beta at L/2; E and zeta stay the crane's."""
    effect = LinkElasticity()
    k, beta, s = effect.equivalent_hinge(crane.params)
    q4 = crane.chain.joints[3]
    assert k == pytest.approx(q4.stiffness, rel=1e-12)
    assert beta == pytest.approx(q4.damping, rel=1e-12)
    assert s == crane.params.link_length / 2
    beam = effect.beam_params(crane.params)
    assert beam.youngs_modulus == pytest.approx(crane.params.youngs_modulus, rel=1e-12)
    assert beam.damping_ratio == pytest.approx(crane.params.damping_ratio, rel=1e-12)
    assert beam.flexible_segments == 8 and beam.pcd == 0


def test_plant_becomes_the_beam_with_the_same_controlled_joints(crane):
    """The plant has the beam's hinges, ``q1 q2 q3`` and ``ee``, and the beam's substeps."""
    plant = Plant(crane, [LinkElasticity(segments=6)])
    assert plant.robot is crane and plant.plant_robot is not crane
    names = {plant.model.joint(i).name for i in range(plant.model.njnt)}
    assert {"q1", "q2", "q3", "beam6_v", "beam6_l"} <= names and "q4" not in names
    assert plant.model.body("ee").id > 0 and plant.model.nu == 3
    n = beam_substeps(plant.plant_robot.params, 6)
    assert plant.substeps == n > 1
    assert plant.model.opt.timestep == pytest.approx(crane.chain.timestep / n)
    plant.set_state(np.array([0.2, 0.3, 12.0]), np.zeros(3))
    assert np.array_equal(plant.joint_state()[0], [0.2, 0.3, 12.0])


def test_stiffness_sets_the_static_tip_compliance(crane):
    """The beam's tip compliance is ``(L - pcd)^2 / stiffness`` (times the midpoint-rule factor)."""
    n = 8
    for stiffness, pcd in ((4.0e5, 2.0), (1.6e6, 5.0)):
        plant = Plant(crane, [LinkElasticity(stiffness=stiffness, pcd=pcd, segments=n)])
        length = crane.params.link_length
        expected = (length - pcd) ** 2 / stiffness * (1 - 1 / (4 * n**2))
        assert _beam_compliance(plant) == pytest.approx(expected, rel=1e-12)


def test_doubling_stiffness_raises_the_bending_frequency_by_sqrt2(crane):
    """Twice the stiffness gives the beam plant's first mode sqrt(2) times the frequency."""
    k0 = LinkElasticity().equivalent_hinge(crane.params)[0]
    freqs = []
    for k in (k0, 2 * k0):
        plant = Plant(crane, [LinkElasticity(stiffness=k, segments=6)])
        joints = [f"beam{i + 1}_v" for i in range(6)]
        freqs.append(bending_frequencies(plant.model, joints, n=1)[0])
    assert freqs[1] / freqs[0] == pytest.approx(np.sqrt(2), rel=1e-9)


def test_damping_sets_the_first_mode_damping_ratio(crane):
    """``damping`` maps to the beam's damping ratio: doubling it doubles zeta."""
    base = LinkElasticity().equivalent_hinge(crane.params)[1]
    zeta = [LinkElasticity(damping=d).beam_params(crane.params).damping_ratio
            for d in (base, 2 * base)]
    assert zeta[0] == pytest.approx(crane.params.damping_ratio, rel=1e-12)
    assert zeta[1] == pytest.approx(2 * zeta[0], rel=1e-12)


def test_rigid_nominal_model_becomes_the_beam_too():
    """On the rigid crane (pcd=0) the effect also builds the flexible boom."""
    rigid = load_robot("crane", pcd=0)
    plant = Plant(rigid, [LinkElasticity(segments=4)])
    assert plant.plant_robot.params.flexible_segments == 4 and plant.model.nq == 3 + 8


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"location": "link2"}, "link3"), ({"stiffness": -1.0}, "stiffness"),
     ({"damping": -2.0}, "damping"), ({"pcd": 8.0}, "pcd"), ({"segments": 0}, "segments"),
     ({"damping": 1e9}, "damping ratio")],
)
def test_bad_parameters_raise(crane, kwargs, match):
    """Bad locations or parameters raise one ValueError naming the problem."""
    with pytest.raises(ValueError, match=match):
        Plant(crane, [LinkElasticity(**kwargs)])


def test_not_available_for_arm6():
    """On arm6 the effect raises a clear ValueError."""
    with pytest.raises(ValueError, match="not available for arm6"):
        Plant(load_robot("arm6"), [LinkElasticity()])


def test_spec_string_round_trips_with_numbers(crane):
    """``parse_spec`` reads stiffness, damping, pcd and segments; ``to_spec`` writes them back."""
    effect = parse_spec("link_elasticity:link3:stiffness=1e6,damping=4000,pcd=3.5,segments=5",
                        crane)
    assert effect == LinkElasticity(stiffness=1e6, damping=4000.0, pcd=3.5, segments=5)
    assert parse_spec(to_spec(effect), crane) == effect
    assert parse_spec(to_spec(LinkElasticity())) == LinkElasticity()


def test_other_effects_keep_the_nominal_robot_and_apply_to_the_beam(crane):
    """Without link_elasticity the plant robot is the nominal one; with it, payloads still apply."""
    assert Plant(crane, [Payload("ee", mass=50.0)]).plant_robot is crane
    plain = Plant(crane, [LinkElasticity(segments=4)])
    loaded = Plant(crane, [LinkElasticity(segments=4), Payload("ee", mass=50.0)])
    assert loaded.model.body_mass.sum() == pytest.approx(plain.model.body_mass.sum() + 50.0)
