"""The arm in 3D for the recording: MuJoCo's own geometry and body poses, as Rerun entities.

``world/arm/<body>`` carries the pose of each body with a joint at every control step (a
``Transform3D``), with its geoms as static children (every type but height fields and SDFs:
meshes from the compiled model, planes as flat boxes, each in its MJCF colour; the world
body's own geoms are not drawn); a body without joints (the point masses ``tip1`` and
``payload``) is a static child of its parent's entity at its fixed offset.
``world/ghost/...`` is the same for the desired pose q_d, drawn faint; ``world/trail`` the
payload's position (the blueprint shows its last seconds as a trail). Poses are MuJoCo's
forward kinematics at the recorded joint angles (``poses``, checked against ``mj_kinematics``):
after ``mj_step`` the plant's own ``xpos`` still lag one substep behind ``qpos``.
MuJoCo quaternions are w, x, y, z; Rerun's are x, y, z, w.

``ArmScene.camera`` is the 3D view's initial eye: it frames a sphere about the first joint
that holds every drawn geom at every joint angle (``reach``), so at every time, seen along the joint axis when all hinges are
parallel (a planar arm) and from the front, right and above otherwise.
"""

from __future__ import annotations

import mujoco
import numpy as np

from . import lazy

rr = lazy.rerun

_GHOST_RGBA = [120, 200, 255, 60]
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)   # MuJoCo's geom rgba
_PLANE_HALF = 5.0      # m, half the side drawn for an infinite plane
#: rad, the vertical field of view of Rerun's 3D camera (its default), and the margin kept
#: around the workspace sphere
_FOV_Y = 0.9
_MARGIN = 1.1
#: the direction the eye looks from when the arm is not planar: front, right, above
_OBLIQUE = np.array([1.0, -1.0, 0.6])


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return q[..., [1, 2, 3, 0]]


class ArmScene:
    """Static geometry of a MuJoCo model and its body poses for a sequence of joint angles."""

    def __init__(self, model_path, payload_body: str = "payload"):
        self.model = model = mujoco.MjModel.from_xml_path(str(model_path))  # its own copy
        self._data = mujoco.MjData(model)
        self.payload_body = payload_body = model.body(payload_body).id
        self._ref_mass = float(model.body_mass[payload_body])   # the MJCF's: drawn at its size
        self._payload_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == payload_body]
        self._payload_radius = {g: float(model.geom_size[g, 0]) for g in self._payload_geoms}
        # entity path below the root of every body; the ones with joints move
        self.path: dict[int, str] = {}
        self.moving: list[int] = []
        for b in range(1, model.nbody):
            name = model.body(b).name or f"body{b}"
            parent = int(model.body_parentid[b])
            if model.body_jntnum[b] > 0 or parent == 0:
                self.path[b] = name
                self.moving.append(b)
            else:
                self.path[b] = f"{self.path[parent]}/{name}"

    def reach(self) -> tuple[np.ndarray, float]:
        """(centre, radius) m, a sphere holding every drawn geom at any joint angles.

        The centre is the first hinge's anchor at q0. Each body turns about its (first)
        joint's anchor, a point fixed in its parent's frame; a bound on that anchor's
        distance from the centre, plus a point's distance from the anchor in the body's
        frame, bounds the point's (the triangle inequality, link by link): a sum of link
        offsets and each geom's offset and bounding radius (``geom_rbound``). A body
        without joints turns with its parent (about its origin, for the bound); a body fixed
        to the world, and the anchor of a joint on one, is where it is at q0.
        """
        m, d = self.model, self._data
        d.qpos[:] = m.qpos0
        mujoco.mj_kinematics(m, d)
        centre = d.xanchor[0].copy() if m.njnt else np.zeros(3)
        pivot = {0: centre}                 # per body, its anchor in its own frame
        bound = {0: 0.0}                    # per body, |anchor - centre| at most
        slack = {}
        static = {0}                        # the world and the bodies fixed to it
        radius = 0.0
        for b in range(1, m.nbody):         # parents come first
            parent = int(m.body_parentid[b])
            joints = list(range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]))
            pivot[b] = m.jnt_pos[joints[0]].copy() if joints else np.zeros(3)
            slack[b] = 2 * max((np.linalg.norm(m.jnt_pos[j] - pivot[b]) for j in joints),
                               default=0.0)
            if parent in static:             # the anchor does not move: its distance exactly
                where = d.xanchor[joints[0]] if joints else d.xpos[b]
                bound[b] = float(np.linalg.norm(where - centre))
            else:
                offset = m.body_pos[b] + _rotate_vector(m.body_quat[b], pivot[b])  # parent's frame
                bound[b] = bound[parent] + float(np.linalg.norm(offset - pivot[parent]))
            if not joints and parent in static:
                static.add(b)
            for g in np.nonzero(m.geom_bodyid == b)[0]:
                if m.geom_type[g] in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD):
                    continue
                radius = max(radius, bound[b] + slack[b] + m.geom_rbound[g]
                             + float(np.linalg.norm(m.geom_pos[g] - pivot[b])))
        return centre, radius

    def camera(self) -> dict[str, list[float]]:
        """The 3D view's eye (``position``, ``look_target``, ``eye_up``, m): the workspace
        sphere of ``reach`` fills the vertical field of view, with a margin."""
        centre, radius = self.reach()
        m, d = self.model, self._data
        d.qpos[:] = m.qpos0
        mujoco.mj_kinematics(m, d)             # world-frame hinge axes: rest orientations
        hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        axes = [_rotate_vector(d.xquat[m.jnt_bodyid[j]], m.jnt_axis[j]) for j in hinges]
        axes = [a / np.linalg.norm(a) for a in axes]
        up = np.array([0.0, 0.0, 1.0])
        planar = len(axes) == m.njnt and all(abs(abs(a @ axes[0]) - 1) < 1e-9 for a in axes)
        if planar and abs(axes[0] @ up) > 0.99:      # a horizontal arm: seen from above
            look, up = up, np.array([0.0, 1.0, 0.0])
        elif planar:
            look = axes[0]
            # the side from which +x (the arm's usual rest direction) runs left to right:
            # the screen's right is (-look) x up
            if np.cross(look, up) @ np.array([1.0, 0.0, 0.0]) > 0:
                look = -look
        else:
            look = _OBLIQUE / np.linalg.norm(_OBLIQUE)
        distance = _MARGIN * radius / np.sin(_FOV_Y / 2)
        return {"position": (centre + distance * look).tolist(), "look_target": centre.tolist(),
                "eye_up": up.tolist()}

    def log_static(self, rec: rr.RecordingStream) -> None:
        """Every geom once, in its body's frame, for the arm and its ghost; the fixed offsets
        of bodies without joints."""
        m = self.model
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for root, rgba in (("world/arm", None), ("world/ghost", _GHOST_RGBA)):
            for b, path in self.path.items():
                if b not in self.moving:
                    rec.log(f"{root}/{path}", rr.Transform3D(
                        translation=m.body_pos[b], quaternion=wxyz_to_xyzw(m.body_quat[b])),
                        static=True)
                for g in np.nonzero(m.geom_bodyid == b)[0]:
                    if g in self._payload_geoms and root == "world/arm":
                        continue  # drawn in proportion to the true mass, see payload()
                    shape = self._shape(int(g), rgba)
                    if shape is not None:
                        rec.log(f"{root}/{path}/{m.geom(g).name or g}", shape, static=True)

    def payload(self, mass: float) -> dict[str, rr.Ellipsoids3D]:
        """The payload's geoms with their volume in proportion to ``mass`` (kg); at the MJCF's
        size where the MJCF's mass is zero (nothing to be in proportion to)."""
        m = self.model
        out = {}
        scale = np.cbrt(max(mass, 0.0) / self._ref_mass) if self._ref_mass > 0 else 1.0
        for g in self._payload_geoms:
            r = self._payload_radius[g] * scale
            out[f"world/arm/{self.path[self.payload_body]}/{m.geom(g).name or g}"] = (
                rr.Ellipsoids3D(centers=[m.geom_pos[g]], half_sizes=[[r, r, r]],
                                colors=[self._rgba(g)], fill_mode="solid"))
        return out

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (steps, nbody - 1, 3) and x, y, z, w quaternions (steps, nbody - 1,
        4) of every body but the world, index b - 1 for body b.

        For a tree of hinges this is ``mj_kinematics`` written over all steps at once (the
        same composition, body by body from the root); other joints fall back to calling it.
        """
        m = self.model
        if not all(t == mujoco.mjtJoint.mjJNT_HINGE for t in m.jnt_type):
            return self._poses_by_mj_kinematics(q)
        one, zero = np.ones(len(q)), np.zeros(len(q))
        pos, quat = [(zero, zero, zero)], [(one, zero, zero, zero)]   # per body, per component
        for b in range(1, m.nbody):                                    # parents come first
            p = m.body_parentid[b]
            xpos = _add(pos[p], _rotate(quat[p], m.body_pos[b]))
            xquat = _multiply(quat[p], m.body_quat[b])
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                anchor = _add(xpos, _rotate(xquat, m.jnt_pos[j]))
                half = 0.5 * (q[:, m.jnt_qposadr[j]] - m.qpos0[m.jnt_qposadr[j]])
                sin = np.sin(half)
                xquat = _multiply(xquat, (np.cos(half), *(sin * a for a in m.jnt_axis[j])))
                norm = np.sqrt(sum(c * c for c in xquat))
                xquat = tuple(c / norm for c in xquat)
                xpos = _add(anchor, tuple(-c for c in _rotate(xquat, m.jnt_pos[j])))
            pos.append(xpos)
            quat.append(xquat)
        pos_out = np.stack([np.stack(p, axis=-1) for p in pos[1:]], axis=1)   # body 0: world
        quat_out = np.stack([np.stack(x, axis=-1) for x in quat[1:]], axis=1)
        return pos_out, wxyz_to_xyzw(quat_out)

    def _poses_by_mj_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.model, self._data
        pos = np.empty((len(q), m.nbody, 3))
        quat = np.empty((len(q), m.nbody, 4))
        qpos, xpos, xquat, kinematics = d.qpos, d.xpos, d.xquat, mujoco.mj_kinematics
        for i, qi in enumerate(q):
            qpos[:] = qi
            kinematics(m, d)
            pos[i], quat[i] = xpos, xquat
        return pos[:, 1:], wxyz_to_xyzw(quat[:, 1:])

    def _rgba(self, g: int) -> np.ndarray:
        """The geom's colour in the MJCF as 0-255: its material's when it has one and no rgba
        of its own (MuJoCo's rule: a geom rgba other than the default wins over the material)."""
        m = self.model
        rgba = m.geom_rgba[g]
        if m.geom_matid[g] >= 0 and np.array_equal(rgba, _DEFAULT_RGBA):
            rgba = m.mat_rgba[m.geom_matid[g]]
        return np.round(255 * np.clip(rgba, 0, 1)).astype(np.uint8)

    def _shape(self, g: int, rgba):
        """The geom ``g`` in its body's frame, coloured ``rgba`` or else as in the MJCF."""
        m = self.model
        size, pos, quat = m.geom_size[g], m.geom_pos[g], wxyz_to_xyzw(m.geom_quat[g])
        kind = m.geom_type[g]
        color = self._rgba(g) if rgba is None else rgba
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            # MuJoCo: centred, along the geom's z; Rerun: starts at the translation, along +z
            axis = _rotate_vector(m.geom_quat[g], np.array([0.0, 0.0, 1.0]))
            start = pos - size[1] * axis
            return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[start],
                                 quaternions=[quat], colors=[color])
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(centers=[pos], half_sizes=[[size[0]] * 3], colors=[color],
                                   fill_mode="solid")
        # MuJoCo and Rerun alike: centred at pos; a cylinder along the geom's z
        if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[pos],
                                  quaternions=[quat], colors=[color], fill_mode="solid")
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=[quat],
                              colors=[color], fill_mode="solid")
        if kind == mujoco.mjtGeom.mjGEOM_PLANE:
            # the z = 0 plane of the geom frame, half sizes x, y (0: infinite, drawn 5 m)
            half = [size[0] or _PLANE_HALF, size[1] or _PLANE_HALF, 0.0]
            return rr.Boxes3D(half_sizes=[half], centers=[pos], quaternions=[quat],
                              colors=[color], fill_mode="solid")
        if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], centers=[pos], quaternions=[quat],
                                   colors=[color], fill_mode="solid")
        if kind == mujoco.mjtGeom.mjGEOM_MESH:
            vertices, faces = self._mesh(g)
            return rr.Mesh3D(vertex_positions=vertices, triangle_indices=faces,
                             albedo_factor=color)
        return None                     # height fields, SDFs: not drawn

    def _mesh(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """The compiled mesh of geom ``g``: its vertices in the body's frame (MuJoCo stores
        them in the mesh's own frame, placed by the geom's pos and quat) and its triangles."""
        m = self.model
        k = m.geom_dataid[g]
        v0, f0 = m.mesh_vertadr[k], m.mesh_faceadr[k]
        local = m.mesh_vert[v0:v0 + m.mesh_vertnum[k]].astype(float)
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, m.geom_quat[g])
        vertices = local @ rotation.reshape(3, 3).T + m.geom_pos[g]
        return vertices, m.mesh_face[f0:f0 + m.mesh_facenum[k]]


# Quaternions (w, x, y, z) and vectors below are tuples of per-step component arrays (or of
# constants): contiguous arrays keep these few dozen numpy operations fast.

def _multiply(a, b):
    """The Hamilton product a b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _rotate(quat, v):
    """The constant vector v rotated by the unit quaternion: v + 2w (u x v) + 2u x (u x v)."""
    w, *u = quat
    t = tuple(2.0 * c for c in _cross(u, v))
    return _add(v, _add(tuple(w * c for c in t), _cross(u, t)))


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a, b):
    return tuple(x + y for x, y in zip(a, b))


def _rotate_vector(wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, v, wxyz)
    return out
