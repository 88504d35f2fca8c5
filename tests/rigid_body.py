"""Independent rigid-body dynamics of an MJCF arm, in numpy, from the XML file itself.

The test witness for the shipped arms: M(q) by the composite-rigid-body algorithm and the bias
C(q, v) v + G(q) by recursive Newton-Euler with zero acceleration (R. Featherstone, *Rigid Body
Dynamics Algorithms*, Springer 2008, ch. 5-6), written in world-frame Plucker coordinates about
the world origin. Nothing is read from ``mujoco.MjModel``: the tree, body frames, inertials,
joint axes, armature and gravity are parsed from the MJCF with ``xml.etree``, with MuJoCo's
default-class rules (an element's class is its ``class``, else the nearest ``childclass`` of its
body or an ancestor, else the top-level default; nested classes inherit from their parents).

Supported: hinge and slide joints (at most one per body), jointless (welded) bodies, body
``pos``/``quat``, ``<inertial>`` with ``pos``, ``quat``, ``mass`` and ``diaginertia`` or
``fullinertia``, joint ``axis``, ``pos`` and ``armature``. Anything else that would change the
dynamics (other orientation attributes, ``ref``, ball or free joints) raises, so the witness
never silently disagrees with the file.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_UNSUPPORTED_BODY = ("axisangle", "euler", "xyaxes", "zaxis")
_UNSUPPORTED_JOINT = ("ref", "springref", "stiffness")


@dataclass(frozen=True)
class Body:
    """One body of the tree, in its parent's frame; ``joint`` is None for a welded body."""

    name: str
    parent: int                      # index into Arm.bodies, -1 for the world
    pos: np.ndarray                  # (3,) body frame origin in the parent frame
    rot: np.ndarray                  # (3, 3) body frame orientation in the parent frame
    mass: float
    com: np.ndarray                  # (3,) centre of mass in the body frame
    inertia: np.ndarray              # (3, 3) inertia about the centre of mass, body frame
    joint: str | None = None         # joint name
    joint_type: str = "hinge"        # "hinge" or "slide"
    axis: np.ndarray | None = None   # (3,) unit joint axis in the body frame
    anchor: np.ndarray | None = None  # (3,) joint position in the body frame
    armature: float = 0.0


@dataclass(frozen=True)
class Arm:
    bodies: tuple[Body, ...]
    dofs: tuple[int, ...]            # body index of each degree of freedom, in joint order
    gravity: np.ndarray              # (3,)

    @property
    def nv(self) -> int:
        return len(self.dofs)


def _vec(text: str | None, default) -> np.ndarray:
    return np.array(default if text is None else [float(x) for x in text.split()], dtype=float)


def quat_to_rot(quat) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion, normalised first as MuJoCo does."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _axis_rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: rotation by ``angle`` about the unit vector ``axis``."""
    k = _skew(axis)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _skew(v) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]], dtype=float)


def _defaults(root: ET.Element) -> dict[str, dict[str, dict[str, str]]]:
    """class name -> element tag -> attributes, each class already merged with its parents."""
    classes: dict[str, dict[str, dict[str, str]]] = {}

    def walk(node: ET.Element, inherited: dict[str, dict[str, str]]) -> None:
        name = node.get("class", "main")
        own = {tag: dict(attrs) for tag, attrs in inherited.items()}
        for child in node:
            if child.tag != "default":
                own.setdefault(child.tag, {}).update(child.attrib)
        classes[name] = own
        for child in node:
            if child.tag == "default":
                walk(child, own)

    top = root.find("default")
    classes["main"] = {}
    if top is not None:
        walk(top, {})
    return classes


def _attrs(elem: ET.Element, childclass: str, classes) -> dict[str, str]:
    merged = dict(classes[elem.get("class", childclass)].get(elem.tag, {}))
    merged.update(elem.attrib)
    return merged


def load(path: str | Path) -> Arm:
    """Parse an MJCF file into an :class:`Arm` (see the module docstring for what is read)."""
    root = ET.parse(path).getroot()
    compiler = root.find("compiler")
    if compiler is not None and compiler.get("angle", "degree") != "radian":
        raise NotImplementedError(f"{path}: only <compiler angle='radian'> is supported")
    option = root.find("option")
    gravity = _vec(None if option is None else option.get("gravity"), [0, 0, -9.81])
    classes = _defaults(root)
    bodies: list[Body] = []

    def walk(elem: ET.Element, parent: int, childclass: str) -> None:
        for tag in _UNSUPPORTED_BODY:
            if tag in elem.attrib:
                raise NotImplementedError(f"{path}: body {elem.get('name')}: {tag}")
        childclass = elem.get("childclass", childclass)
        mass, com, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
        inertial = elem.find("inertial")
        if inertial is not None:
            a = inertial.attrib
            mass, com = float(a["mass"]), _vec(a.get("pos"), [0, 0, 0])
            if "fullinertia" in a:
                ixx, iyy, izz, ixy, ixz, iyz = _vec(a["fullinertia"], None)
                inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            else:
                r = quat_to_rot(_vec(a.get("quat"), [1, 0, 0, 0]))
                inertia = r @ np.diag(_vec(a["diaginertia"], None)) @ r.T
        joints = [_attrs(j, childclass, classes) for j in elem.findall("joint")]
        if len(joints) > 1:
            raise NotImplementedError(f"{path}: body {elem.get('name')} has {len(joints)} joints")
        joint = {}
        if joints:
            j = joints[0]
            jtype = j.get("type", "hinge")
            if jtype not in ("hinge", "slide"):
                raise NotImplementedError(f"{path}: joint {j.get('name')} is {jtype}")
            for tag in _UNSUPPORTED_JOINT:
                if float(j.get(tag, "0").split()[0]) != 0:
                    raise NotImplementedError(f"{path}: joint {j.get('name')}: {tag}")
            axis = _vec(j.get("axis"), [0, 0, 1])
            joint = dict(joint=j["name"], joint_type=jtype, axis=axis / np.linalg.norm(axis),
                         anchor=_vec(j.get("pos"), [0, 0, 0]),
                         armature=float(j.get("armature", 0.0)))
        bodies.append(Body(name=elem.get("name", ""), parent=parent,
                           pos=_vec(elem.get("pos"), [0, 0, 0]),
                           rot=quat_to_rot(_vec(elem.get("quat"), [1, 0, 0, 0])),
                           mass=mass, com=com, inertia=inertia, **joint))
        me = len(bodies) - 1
        for child in elem.findall("body"):
            walk(child, me, childclass)

    for top in root.find("worldbody").findall("body"):
        walk(top, -1, "main")
    dofs = tuple(i for i, b in enumerate(bodies) if b.joint is not None)
    return Arm(bodies=tuple(bodies), dofs=dofs, gravity=gravity)


def _kinematics(arm: Arm, q):
    """World rotation, origin, joint motion subspace S (6,) of every body at q.

    Plucker motion vectors (omega, v_O) about the world origin O: a hinge with world axis a
    through the point o has S = (a, o x a); a slide has S = (0, a).
    """
    qof = {b: q[i] for i, b in enumerate(arm.dofs)}
    R, p, S = [], [], []
    for i, b in enumerate(arm.bodies):
        Rp, pp = (np.eye(3), np.zeros(3)) if b.parent < 0 else (R[b.parent], p[b.parent])
        Ri, pi = Rp @ b.rot, pp + Rp @ b.pos
        s = None
        if b.joint is not None:
            anchor = pi + Ri @ b.anchor
            a = Ri @ b.axis
            if b.joint_type == "hinge":
                Ri = Ri @ _axis_rot(b.axis, qof[i])
                pi = anchor - Ri @ b.anchor
                s = np.concatenate([a, np.cross(anchor, a)])
            else:
                pi = pi + a * qof[i]
                s = np.concatenate([np.zeros(3), a])
        R.append(Ri)
        p.append(pi)
        S.append(s)
    return R, p, S


def _spatial_inertia(b: Body, R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """6x6 inertia about the world origin, acting on (omega, v_O) and giving (L_O, momentum)."""
    c = p + R @ b.com
    cx = _skew(c)
    Ic = R @ b.inertia @ R.T
    return np.block([[Ic + b.mass * cx @ cx.T, b.mass * cx], [b.mass * cx.T, b.mass * np.eye(3)]])


def _cross_motion(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    w, v0 = v[:3], v[3:]
    return np.concatenate([np.cross(w, m[:3]), np.cross(w, m[3:]) + np.cross(v0, m[:3])])


def _cross_force(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    w, v0 = v[:3], v[3:]
    return np.concatenate([np.cross(w, f[:3]) + np.cross(v0, f[3:]), np.cross(w, f[3:])])


def mass_matrix(arm: Arm, q) -> np.ndarray:
    """M(q) by the composite-rigid-body algorithm, armature added to the diagonal.

    M_ij = S_i^T I^c_j S_j for dof i on the path from the root to dof j's body, where I^c_j is
    the summed spatial inertia of the subtree of j's body (bodies are listed parents first).
    """
    R, p, S = _kinematics(arm, np.asarray(q, dtype=float))
    Ic = [_spatial_inertia(b, R[i], p[i]) for i, b in enumerate(arm.bodies)]
    for i in range(len(arm.bodies) - 1, -1, -1):
        if arm.bodies[i].parent >= 0:
            Ic[arm.bodies[i].parent] = Ic[arm.bodies[i].parent] + Ic[i]
    col = {b: k for k, b in enumerate(arm.dofs)}
    M = np.zeros((arm.nv, arm.nv))
    for j, bj in enumerate(arm.dofs):
        f = Ic[bj] @ S[bj]
        M[j, j] = S[bj] @ f + arm.bodies[bj].armature
        a = arm.bodies[bj].parent
        while a >= 0:
            if a in col:
                M[col[a], j] = M[j, col[a]] = S[a] @ f
            a = arm.bodies[a].parent
    return M


def bias(arm: Arm, q, v) -> np.ndarray:
    """C(q, v) v + G(q): recursive Newton-Euler at zero joint acceleration, gravity as a base
    acceleration -g."""
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    R, p, S = _kinematics(arm, q)
    vof = {b: v[i] for i, b in enumerate(arm.dofs)}
    n = len(arm.bodies)
    V, A, F = [None] * n, [None] * n, [None] * n
    for i, b in enumerate(arm.bodies):
        Vp = np.zeros(6) if b.parent < 0 else V[b.parent]
        Ap = np.concatenate([np.zeros(3), -arm.gravity]) if b.parent < 0 else A[b.parent]
        if b.joint is None:
            V[i], A[i] = Vp, Ap
        else:
            V[i] = Vp + S[i] * vof[i]
            A[i] = Ap + _cross_motion(V[i], S[i]) * vof[i]
        I = _spatial_inertia(b, R[i], p[i])
        F[i] = I @ A[i] + _cross_force(V[i], I @ V[i])
    for i in range(n - 1, -1, -1):
        if arm.bodies[i].parent >= 0:
            F[arm.bodies[i].parent] = F[arm.bodies[i].parent] + F[i]
    return np.array([S[b] @ F[b] for b in arm.dofs])
