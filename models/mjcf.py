"""Build the MuJoCo model of a :class:`~simgap.models.chain.Chain` through ``MjSpec``.

A frame's transition ``F0 J1 F1 J2 F2`` (fixed moves ``F``, joint moves ``J``) becomes one
MuJoCo body placed at ``F0 F1 F2`` whose joints are ``J1`` and ``J2`` conjugated by the
fixed moves that follow them: ``F0 J1 F1 J2 F2 = (F0 F1 F2) (G1^-1 J1 G1) (G2^-1 J2 G2)``
with ``G1 = F1 F2`` and ``G2 = F2``. The body frame is then exactly the seed's ``O_i``,
so ``xpos`` of a body is the origin of the seed's frame and no massless bodies are needed.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from simgap.models.chain import Chain, Frame, Move, fixed_transform

#: Contact bits: robot geoms collide with the world's surfaces, never with each other.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 0
SURFACE_CONTYPE, SURFACE_CONAFFINITY = 0, 1


def add_surface(body: mujoco.MjsBody, spec: mujoco.MjSpec, **geom: object) -> mujoco.MjsGeom:
    """Add a geom the robot can touch, and switch contact detection on.

    The nominal model touches nothing, so it is built with contacts disabled (collision
    detection was over half the cost of an arm6 step); every surface goes through here.
    """
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return body.add_geom(contype=SURFACE_CONTYPE, conaffinity=SURFACE_CONAFFINITY, **geom)


def _quat(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
    return quat


def _fixed_parts(moves: tuple[Move, ...]) -> tuple[np.ndarray, list[tuple[Move, np.ndarray]]]:
    """Body transform and, per joint move, the fixed transform that follows it."""
    fixed = [mv for mv in moves if not mv.is_joint]
    joints = []
    for k, mv in enumerate(moves):
        if mv.is_joint:
            after = [m for m in moves[k + 1 :] if not m.is_joint]
            joints.append((mv, fixed_transform(after)))
    return fixed_transform(fixed), joints


def _add_frame(spec_parent: mujoco.MjsBody, frame: Frame, chain: Chain) -> mujoco.MjsBody:
    body_tf, joints = _fixed_parts(frame.moves)
    body = spec_parent.add_body(name=frame.name, pos=body_tf[:3, 3], quat=_quat(body_tf[:3, :3]))
    if frame.mass > 0:
        body.explicitinertial = True
        body.mass = frame.mass
        body.ipos = np.asarray(frame.com, float)
        if len(frame.inertia) == 6:
            body.fullinertia = np.asarray(frame.inertia, float)
        else:
            body.inertia = np.asarray(frame.inertia, float)
    by_name = {j.name: j for j in chain.joints}
    for mv, after in joints:
        spec_j = by_name[str(mv.value)]
        rot, trans = after[:3, :3], after[:3, 3]
        jtype = mujoco.mjtJoint.mjJNT_HINGE if mv.kind[0] == "r" else mujoco.mjtJoint.mjJNT_SLIDE
        body.add_joint(
            name=spec_j.name,
            type=jtype,
            axis=rot.T @ mv.axis,
            pos=-rot.T @ trans,
            range=list(spec_j.range),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            stiffness=spec_j.stiffness,
            damping=spec_j.damping,
            springref=spec_j.springref,
            armature=spec_j.armature,
        )
    return body


def add_scene(spec: mujoco.MjSpec, floor_half_size: float) -> None:
    """Light, sky, a checkered floor (1 m squares, a visual only) and the offscreen size.

    The floor has no contact bits (``add_surface`` makes the surfaces things touch); the
    sky is a blue gradient and the squares let a viewer read distances and motion.
    """
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=64, height=64,
                     rgb1=[0.55, 0.7, 0.9], rgb2=[0.95, 0.97, 1.0])
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=64, height=64,
                     rgb1=[0.82, 0.82, 0.8], rgb2=[0.7, 0.7, 0.68])
    grid = spec.add_material(name="floor")
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    grid.texrepeat = [floor_half_size, floor_half_size]  # one square per metre
    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 4], dir=[0, 0, -1],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                   size=[floor_half_size, floor_half_size, 0.05], material="floor",
                   contype=0, conaffinity=0)


def floor_half_size(chain: Chain) -> float:
    """Half the floor's side, m: at least 3, else the chain's reach plus a metre.

    The reach is the sum of the chain's fixed shifts and its slides' upper limits.
    """
    upper = {j.name: abs(j.range[1]) for j in chain.joints}
    reach = sum(abs(float(upper.get(m.value, 0.0) if m.is_joint else m.value))
                for f in chain.frames for m in f.moves if m.kind[0] == "t")
    return float(max(3.0, math.ceil(reach) + 1.0))


def build_spec(chain: Chain, model_name: str) -> mujoco.MjSpec:
    """The nominal ``MjSpec``: bodies named after frames, one motor (gear 1) per actuated joint."""
    spec = mujoco.MjSpec()
    spec.modelname = model_name
    spec.option.timestep = chain.timestep
    spec.option.gravity = np.asarray(chain.gravity, float)
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{chain.integrator.upper()}")
    spec.compiler.degree = False
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)  # see add_surface
    add_scene(spec, floor_half_size(chain))
    bodies: dict[str, mujoco.MjsBody] = {"world": spec.worldbody}
    for frame in chain.frames:
        bodies[frame.name] = _add_frame(bodies[frame.parent], frame, chain)
    _add_geometry(chain, bodies)
    for j in chain.actuated:
        spec.add_actuator(
            name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gear=[1, 0, 0, 0, 0, 0], ctrlrange=[-j.effort, j.effort],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
    return spec


def _add_geometry(chain: Chain, bodies: dict[str, mujoco.MjsBody]) -> None:
    """Massless capsules from each frame to its children, and a sphere at each mass point."""
    for frame in chain.frames:
        parent = bodies[frame.parent]
        child_pos = np.asarray(bodies[frame.name].pos, float)
        if np.linalg.norm(child_pos) > 1e-9:
            parent.add_geom(
                name=f"{frame.parent}_to_{frame.name}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=np.r_[np.zeros(3), child_pos], size=[frame.radius, 0, 0],
                rgba=[0.3, 0.45, 0.7, 1], contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY,
                mass=0, density=0, group=1,
            )
        if frame.mass > 0:
            bodies[frame.name].add_geom(
                name=f"{frame.name}_mass", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                pos=np.asarray(frame.com, float), size=[1.3 * frame.radius, 0, 0],
                rgba=[0.9, 0.5, 0.2, 1], contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY,
                mass=0, density=0, group=1,
            )
