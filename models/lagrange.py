"""The seeds' analytic model in CasADi: matrix method plus Lagrange's equations.

For each frame ``O_i`` with transform ``A_0i(q)`` and pseudo-inertia ``H_i``:
``T_i = 1/2 tr(dA_0i H_i dA_0i^T)`` and ``P_i = -m_i G^T A_0i R_i`` (seed 001, eqs. 1-2).
Lagrange's equations ``d/dt dT/dqd - dT/dq + dP/dq = Q`` give ``M(q) qdd + h(q, qd) = Q``
with ``M = d2T/dqd2`` and ``h = (d2T/dqd dq) qd - dT/dq + dP/dq``, all derived
symbolically by CasADi's algorithmic differentiation. Joint springs, dampers and
armature of the chain enter as MuJoCo applies them, so the model equals ``mj_inverse``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from simgap.models.chain import Chain, frame_transforms


@dataclass(frozen=True)
class AnalyticModel:
    """CasADi functions over the chain's coordinates (``joint_names`` order).

    Attributes:
        mass_matrix: ``M(q)``, (n, n).
        bias: ``h(q, qd)``: Coriolis, centrifugal and gravity forces, (n,).
        passive: spring and damper forces ``-K (q - q_ref) - D qd``, (n,).
        forward_dynamics: ``qdd(q, qd, u)`` with ``u`` the actuator inputs, (n,).
        inverse_dynamics: ``Q(q, qd, qdd) = M qdd + h - passive``: the generalised
            force (actuated rows equal ``u``), as MuJoCo's ``qfrc_inverse``.
        ee_position: ``Function(q) -> (3,)``, world position of the ``ee`` frame origin
            (stacked ``ee_*`` frames, (3k,), for robots with several end effectors).
        frame_position: ``{frame: Function(q) -> (3,)}`` for every frame origin.
        energy: ``(T, P)`` kinetic and potential energy, for checks.
        actuation: the (n, nu) matrix mapping actuator inputs to generalised forces.

    """

    mass_matrix: ca.Function
    bias: ca.Function
    passive: ca.Function
    forward_dynamics: ca.Function
    inverse_dynamics: ca.Function
    ee_position: ca.Function
    frame_position: dict[str, ca.Function]
    energy: ca.Function
    actuation: np.ndarray


def build_analytic(chain: Chain) -> AnalyticModel:
    """Derive the analytic model of ``chain`` symbolically."""
    n = len(chain.joints)
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    transforms = frame_transforms(chain, q, ca)
    g_row = ca.DM([[*chain.gravity, 0.0]])

    kinetic = ca.SX(0)
    potential = ca.SX(0)
    for f in chain.frames:
        if f.mass == 0:
            continue
        a = transforms[f.name]
        da = ca.reshape(ca.jtimes(ca.vec(a), q, qd), 4, 4)
        h = ca.DM(f.pseudo_inertia)
        kinetic += 0.5 * ca.trace(da @ h @ da.T)
        r = ca.DM([*f.com, 1.0])
        potential += -f.mass * (g_row @ a @ r)
    armature = np.array([j.armature for j in chain.joints])
    kinetic += 0.5 * ca.dot(qd, armature * qd)

    mass = ca.simplify(ca.hessian(kinetic, qd)[0])
    dt_dqd = ca.gradient(kinetic, qd)
    bias = ca.jtimes(dt_dqd, q, qd) - ca.gradient(kinetic, q) + ca.gradient(potential, q)
    stiff = np.array([j.stiffness for j in chain.joints])
    damp = np.array([j.damping for j in chain.joints])
    qref = np.array([j.springref for j in chain.joints])
    passive = -stiff * (q - qref) - damp * qd

    act_rows = [k for k, j in enumerate(chain.joints) if j.actuated]
    actuation = np.zeros((n, len(act_rows)))
    actuation[act_rows, range(len(act_rows))] = 1.0
    u = ca.SX.sym("u", len(act_rows))

    opts = {"cse": True}
    f_mass = ca.Function("mass_matrix", [q], [mass], ["q"], ["M"], opts)
    f_bias = ca.Function("bias", [q, qd], [bias], ["q", "qd"], ["h"], opts)
    f_passive = ca.Function("passive", [q, qd], [passive], ["q", "qd"], ["tau"], opts)
    rhs = ca.mtimes(ca.DM(actuation), u) + passive - bias
    f_fd = ca.Function(
        "forward_dynamics", [q, qd, u], [ca.solve(mass, rhs)], ["q", "qd", "u"], ["qdd"], opts
    )
    f_id = ca.Function(
        "inverse_dynamics", [q, qd, qdd], [ca.mtimes(mass, qdd) + bias - passive],
        ["q", "qd", "qdd"], ["u"], opts,
    )
    positions = {
        name: ca.Function(f"{name}_position", [q], [tf[:3, 3]], ["q"], ["p"], opts)
        for name, tf in transforms.items() if name != "world"
    }
    ee_names = ["ee"] if "ee" in transforms else sorted(k for k in transforms if k[:3] == "ee_")
    f_ee = ca.Function(
        "ee_position", [q], [ca.vertcat(*[transforms[k][:3, 3] for k in ee_names])], ["q"], ["p"]
    )
    f_energy = ca.Function("energy", [q, qd], [kinetic, potential], ["q", "qd"], ["T", "P"])
    return AnalyticModel(
        f_mass, f_bias, f_passive, f_fd, f_id, f_ee, positions, f_energy, actuation
    )
