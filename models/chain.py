"""A robot as a tree of frames linked by the seeds' transition matrices.

Each frame ``O_i`` is reached from its parent by a product of elementary moves
(``rz(q1) tz(a1) rx(-pi/2)`` is seed 001's ``A01``). A move's value is either a number
(a fixed shift or turn) or the name of a joint coordinate. This one description is the
single source of truth from which both the MuJoCo model (:mod:`simgap.models.mjcf`) and
the CasADi analytic model (:mod:`simgap.models.lagrange`) are generated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

MoveKind = Literal["rx", "ry", "rz", "tx", "ty", "tz"]
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Move:
    """One elementary move of a transition matrix: a turn ``r*`` or a shift ``t*``.

    Args:
        kind: ``"rx" | "ry" | "rz"`` (turn, rad) or ``"tx" | "ty" | "tz"`` (shift, m).
        value: a number, or the name of the joint coordinate that drives the move.

    """

    kind: MoveKind
    value: float | str

    @property
    def axis(self) -> np.ndarray:
        """Unit vector of the move's axis in the frame it acts in."""
        a = np.zeros(3)
        a[_AXES[self.kind[1]]] = 1.0
        return a

    @property
    def is_joint(self) -> bool:
        """True when a joint coordinate drives the move."""
        return isinstance(self.value, str)


@dataclass(frozen=True)
class Joint:
    """A generalised coordinate with its limits and passive properties (SI units).

    Args:
        name: coordinate name (``q1`` ...), also the MuJoCo joint and actuator name.
        range: position limits (rad or m).
        effort: actuator limit, N m (hinge) or N (slide).
        stiffness: spring stiffness towards ``springref`` (N m/rad or N/m).
        damping: viscous damping (N m s/rad or N s/m).
        springref: spring rest position.
        armature: rotor inertia added to the joint's diagonal (kg m^2 or kg).
        actuated: False for fictitious (elastic) joints that have no motor.

    """

    name: str
    range: tuple[float, float]
    effort: float
    stiffness: float = 0.0
    damping: float = 0.0
    springref: float = 0.0
    armature: float = 0.0
    actuated: bool = True

    def __post_init__(self) -> None:
        lo, hi = self.range
        if not lo < hi:
            raise ValueError(f"joint {self.name}: empty range {self.range}")
        if self.effort <= 0:
            raise ValueError(f"joint {self.name}: effort must be > 0, got {self.effort}")
        for attr in ("stiffness", "damping", "armature"):
            if getattr(self, attr) < 0:
                raise ValueError(f"joint {self.name}: {attr} must be >= 0")


@dataclass(frozen=True)
class Frame:
    """A link frame ``O_i`` and the mass it carries.

    Args:
        name: frame (and MuJoCo body) name.
        parent: parent frame name, ``"world"`` for the base.
        moves: the transition ``A_{parent,i}`` as a product of moves, left to right.
        mass: link mass, kg (0 for a massless marker frame such as ``ee``).
        com: centre of mass in this frame, m.
        inertia: the inertia tensor about the centre of mass in this frame's axes,
            kg m^2: three principal moments ``(ixx, iyy, izz)`` or the full tensor
            ``(ixx, iyy, izz, ixy, ixz, iyz)`` (MuJoCo's ``fullinertia`` order).
        radius: radius of the drawn link, m (visual and contact geometry only).

    """

    name: str
    parent: str
    moves: tuple[Move, ...]
    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, ...] = (0.0, 0.0, 0.0)
    radius: float = 0.04

    def __post_init__(self) -> None:
        if self.mass < 0:
            raise ValueError(f"frame {self.name}: negative mass {self.mass}")
        if len(self.inertia) not in (3, 6):
            raise ValueError(f"frame {self.name}: inertia needs 3 (principal) or 6 (full tensor) "
                             f"values, got {len(self.inertia)}")
        moments = np.linalg.eigvalsh(self.inertia_matrix)
        scale = max(float(np.max(np.abs(moments))), 1e-12)
        if moments[0] < -1e-9 * scale:
            raise ValueError(f"frame {self.name}: inertia {self.inertia} is not positive "
                             "semi-definite")
        i1, i2, i3 = moments
        if i1 + i2 < i3 - 1e-9 * scale:
            raise ValueError(f"frame {self.name}: inertia {self.inertia} breaks the triangle rule")

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The 3x3 inertia tensor about the centre of mass, kg m^2."""
        if len(self.inertia) == 3:
            return np.diag(np.asarray(self.inertia, float))
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], float)

    @property
    def pseudo_inertia(self) -> np.ndarray:
        """The 4x4 matrix ``H_i = integral of R R^T dm`` of seed 001's ``T_i = tr(dA H dA^T)/2``."""
        c = np.asarray(self.com)
        inertia = self.inertia_matrix
        second = 0.5 * np.trace(inertia) * np.eye(3) - inertia + self.mass * np.outer(c, c)
        h = np.zeros((4, 4))
        h[:3, :3] = second
        h[:3, 3] = h[3, :3] = self.mass * c
        h[3, 3] = self.mass
        return h


@dataclass(frozen=True)
class Chain:
    """A tree of frames plus its joints: everything both models are built from.

    Args:
        frames: frames in an order where each parent precedes its children.
        joints: the generalised coordinates, actuated ones first in actuator order.
        gravity: gravity vector in the world frame, m/s^2.
        timestep: the MuJoCo integration step, s.
        integrator: MuJoCo's integrator: ``"implicitfast"`` (default: damping and springs
            implicit, a quarter of RK4's cost per step) or ``"RK4"``, ``"Euler"``, ``"implicit"``.

    """

    frames: tuple[Frame, ...]
    joints: tuple[Joint, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    timestep: float = 0.002
    integrator: str = "implicitfast"

    def __post_init__(self) -> None:
        names = {"world"}
        joint_names = {j.name for j in self.joints}
        used: list[str] = []
        for f in self.frames:
            if f.parent not in names:
                raise ValueError(f"frame {f.name}: parent {f.parent!r} is not defined before it")
            if f.name in names:
                raise ValueError(f"frame {f.name} defined twice")
            names.add(f.name)
            for mv in f.moves:
                if mv.is_joint:
                    if mv.value not in joint_names:
                        raise ValueError(f"frame {f.name}: unknown joint {mv.value!r}")
                    used.append(str(mv.value))
        missing = joint_names - set(used)
        if missing or len(used) != len(set(used)):
            raise ValueError(f"every joint must drive exactly one move (check {sorted(missing)})")

    def joint_kind(self, name: str) -> str:
        """``"hinge"`` or ``"slide"``."""
        for f in self.frames:
            for mv in f.moves:
                if mv.value == name:
                    return "hinge" if mv.kind[0] == "r" else "slide"
        raise ValueError(f"no joint named {name!r}")

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All generalised coordinates, in the analytic model's order."""
        return tuple(j.name for j in self.joints)

    @property
    def actuated(self) -> tuple[Joint, ...]:
        """The actuated joints, in actuator order."""
        return tuple(j for j in self.joints if j.actuated)

    def limits(self, actuated: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits (rad or m) of all joints, or only the actuated ones."""
        joints = self.actuated if actuated else self.joints
        return np.array([j.range[0] for j in joints]), np.array([j.range[1] for j in joints])

    def frame(self, name: str) -> Frame:
        """The frame called ``name``."""
        for f in self.frames:
            if f.name == name:
                return f
        raise ValueError(f"no frame named {name!r}")


def move_matrix(move: Move, value: Any, lib: Any = np) -> Any:
    """The 4x4 matrix of one move, in numpy or in CasADi (``lib=casadi``).

    In numpy, ``value`` of any shape ``(...)`` gives ``(..., 4, 4)``; in CasADi, an SX scalar.
    """
    k, ax = move.kind[0], _AXES[move.kind[1]]
    if lib is np:
        value = np.asarray(value, dtype=float)
        m = np.broadcast_to(np.eye(4), value.shape + (4, 4)).copy()
        c, s = (np.cos(value), np.sin(value)) if k == "r" else (None, None)
        if k == "t":
            m[..., ax, 3] = value
            return m
        i, j = [(1, 2), (2, 0), (0, 1)][ax]
        m[..., i, i] = c
        m[..., j, j] = c
        m[..., i, j] = -s
        m[..., j, i] = s
        return m
    m = lib.SX.eye(4)
    if k == "t":
        m[ax, 3] = value
        return m
    i, j = [(1, 2), (2, 0), (0, 1)][ax]
    c, s = lib.cos(value), lib.sin(value)
    m[i, i] = c
    m[j, j] = c
    m[i, j] = -s
    m[j, i] = s
    return m


#: A step of :func:`frame_position`'s plan: ``("c", 3x4 matrix)`` (fixed moves multiplied
#: out), ``("r", (i, j), k)`` (a turn mixing columns i, j by joint k) or ``("t", axis, k)``.
_Step = tuple[Any, ...]
_PLANS: dict[tuple[int, str], tuple[Chain, tuple[_Step, ...]]] = {}


def _position_plan(chain: Chain, frame: str) -> tuple[_Step, ...]:
    """The moves from the world to ``frame``, fixed runs multiplied out once (cached)."""
    key = (id(chain), frame)
    hit = _PLANS.get(key)
    if hit is not None and hit[0] is chain:
        return hit[1]
    path, name = [], frame
    while name != "world":
        f = chain.frame(name)
        path.append(f)
        name = f.parent
    index = {n: k for k, n in enumerate(chain.joint_names)}
    steps: list[_Step] = []
    fixed: np.ndarray | None = None
    for mv in (mv for f in reversed(path) for mv in f.moves):
        if not mv.is_joint:
            m = move_matrix(mv, float(mv.value))
            fixed = m if fixed is None else fixed @ m
            continue
        if fixed is not None:
            steps.append(("c", fixed))
            fixed = None
        ax, k = _AXES[mv.kind[1]], index[mv.value]
        steps.append(("r", [(1, 2), (2, 0), (0, 1)][ax], k) if mv.kind[0] == "r" else ("t", ax, k))
    if fixed is not None:
        steps.append(("c", fixed))
    plan = tuple(steps)
    _PLANS[key] = (chain, plan)
    return plan


def frame_position(chain: Chain, q: np.ndarray, frame: str = "ee") -> np.ndarray:
    """World position of ``frame``'s origin: batched numpy forward kinematics.

    The product of the moves' matrices (:func:`move_matrix`) from the world to ``frame``,
    with runs of fixed moves multiplied out once per chain and each joint's move applied
    to the columns it mixes, so a call costs a few NumPy operations per joint.

    Args:
        chain: the robot's frame tree (``robot.chain``).
        q: joint coordinates, ``(..., n)`` in ``chain.joint_names`` order (rad or m).
        frame: the frame whose origin is wanted.

    Returns:
        ``(..., 3)`` positions, m. Equals MuJoCo's ``xpos`` of the body named ``frame``.

    """
    q = np.asarray(q, dtype=float)
    a = np.zeros(q.shape[:-1] + (3, 4))  # the top three rows of the running transform
    a[..., 0, 0] = a[..., 1, 1] = a[..., 2, 2] = 1.0
    for step in _position_plan(chain, frame):
        kind = step[0]
        if kind == "c":
            a = a @ step[1]
        elif kind == "r":
            (i, j), v = step[1], q[..., step[2], None]
            c, s = np.cos(v), np.sin(v)
            ci, cj = a[..., i].copy(), a[..., j]
            a[..., i] = ci * c + cj * s
            a[..., j] = cj * c - ci * s
        else:
            a[..., 3] += a[..., step[1]] * q[..., step[2], None]
    return a[..., 3].copy()


def frame_transforms(chain: Chain, q: Any, lib: Any = np) -> dict[str, Any]:
    """Absolute transforms ``A_0i`` of every frame for ``q`` (in ``joint_names`` order)."""
    index = {n: k for k, n in enumerate(chain.joint_names)}
    out: dict[str, Any] = {"world": np.eye(4) if lib is np else lib.SX.eye(4)}
    for f in chain.frames:
        a = out[f.parent]
        for mv in f.moves:
            v = q[index[mv.value]] if mv.is_joint else float(mv.value)
            a = a @ move_matrix(mv, v, lib) if lib is np else lib.mtimes(a, move_matrix(mv, v, lib))
        out[f.name] = a
    return out


def fixed_transform(moves: Sequence[Move]) -> np.ndarray:
    """Product of moves that are all fixed (no joint)."""
    a = np.eye(4)
    for mv in moves:
        if mv.is_joint:
            raise ValueError("fixed_transform got a joint move")
        a = a @ move_matrix(mv, float(mv.value))
    return a
