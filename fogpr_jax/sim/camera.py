r"""A simulated depth camera: feedback points through a z-buffer, with occlusion, depth noise
growing with :math:`z^2` and pixel quantisation.

The paper tracks points on the cloth with a camera; points disappear when the cloth folds over
them or a gripper passes in front, and the depth gets noisier with distance. This module is that
sensor as a pure function of the scene state (jit, vmap over worlds and over camera params).

.. code-block:: python

    from fogpr_jax import sim
    env = sim.load("towel_folding", sensor="camera")       # the scene's default camera
    obs = env.observe(state, env.default_params(), key)    # occluded points: mask False
    view = sim.camera.sense_env(env, state, key)           # + depth buffer, pixels, counters

Camera (pinhole, OpenCV axes: x right, y down, z forward; a camera point :math:`X = R^T (p - t)`
for a world point :math:`p`, with :math:`R` camera → world and :math:`t` the optical centre):

.. math::  u = f_x X_x / X_z + c_x, \qquad v = f_y X_y / X_z + c_y

in pixels of the image (``width`` × ``height``; pixel ``(i, j)`` covers
:math:`[j, j+1) \times [i, i+1)`, its centre is at :math:`(j + ½, i + ½)`). The defaults are a
Kinect-v1-like depth camera: 640 × 480 pixels, 45° vertical field of view
(:math:`f_x = f_y = 579.4` px; the Kinect's is ≈ 580 px), principal point at the centre.

Depth buffer: the cloth's surface (the MuJoCo flex's triangles, ``model.flex_elem``), the
grippers' boxes (their geoms in the scene) and, with the robot on, the YuMi's arm and gripper
geoms (boxes, and capsules as octagonal prisms with pyramid caps; the torso stands behind and
below the workspace from every default camera and is not drawn), rasterised into a
**160 × 120** z-buffer (a quarter of the image in each direction: one buffer pixel is ≈ 5 mm at
0.8 m). Each triangle is drawn over a fixed window of buffer pixels from the corner of its
bounding box (static shapes), with the depth at each covered pixel centre interpolated
perspective-correctly (:math:`1/z` is affine in the image), and all candidates meet in one
scatter-min. The cloth's window is twice its largest triangle at rest (stretch, motion towards
the camera). The rigid shapes (grippers, robot) are drawn at half the buffer's resolution
(``rigid_scale``: 80 × 60, ≈ 1 cm at 0.8 m) and widened to it, in four size classes with a
window each (1.5 times the class's largest triangle at rest), and only their triangles that face
the camera and are in view (closed convex shapes: the back faces are always covered; at most
60 % of a class). A triangle larger than its window, or beyond a class's 60 %, is drawn clipped
and counted (``CameraObs.n_clipped``); a triangle crossing the near plane is dropped and counted
(``n_culled``). The default scenes clip and cull none over their scripted motions
(``tests/sim/test_camera.py``, ``benchmarks/bench_camera.py``). The flex is drawn as its
mid-surface (the cloth is thin); MuJoCo's renderer draws a 2-D flex ``flex_radius`` (4-6 mm, its
collision margin) in front of and behind it. Against MuJoCo's renderer at the same pose and
intrinsics with that margin set to zero, the buffers agree to < 1 mm and visibility to ≥ 99 %
(``tests/sim/test_camera.py``).

Visibility: a point is seen when it lies in front of the near plane, inside the image, and

.. math::  z \le D[\lfloor v s_y \rfloor, \lfloor u s_x \rfloor] + \text{depth\_tol}

(:math:`D` the buffer, :math:`s` = buffer / image size): nothing is more than ``depth_tol``
(default 1 cm) in front of it along its pixel. The test is one-sided, so a point at the cloth's
edge whose buffer pixel sees the table behind stays visible.

Depth noise: axial noise of a structured-light camera, Nguyen, Izadi & Lovell, "Modeling Kinect
sensor noise for improved 3D reconstruction and tracking", 3DIMPVT 2012, for surfaces at
10°-60° to the optical axis:

.. math::  \sigma_z(z) = \sigma_0 + \sigma_2 (z - z_\text{ref})^2, \quad
           \sigma_0 = 1.2\,\text{mm},\ \sigma_2 = 1.9\,\text{mm/m}^2,\ z_\text{ref} = 0.4\,\text{m}

(z in metres; ``CameraParams.sigma0/sigma2/z_ref``). Khoshelham & Elberink, "Accuracy and
resolution of Kinect depth data for indoor mapping applications", Sensors 12 (2012): σ_z ≈
1.425e-3 · z² m is the same family with ``sigma0=0, sigma2=1.425e-3, z_ref=0``.

Observed point: the tracker finds the point's pixel; the camera returns the centre of that image
pixel deprojected at the noisy depth of the point:

.. math::  \tilde z = z + \sigma_z(z)\,\varepsilon,\quad
           \tilde X = \tilde z\,\big((\lfloor u \rfloor + ½ - c_x)/f_x,\ (\lfloor v \rfloor + ½ - c_y)/f_y,\ 1\big),
           \quad \tilde p = R \tilde X + t

so the lateral error is at most half a pixel (±0.7 mm at 0.8 m) and the axial one
:math:`\sigma_z` (≈ 1.4 mm at 0.8 m). Lost points keep these values (consumers use the mask).

The static parts (triangles, meshes, windows, resolution) live in a :class:`Camera` built once
per scene; the numbers (intrinsics, pose, tolerance, noise) are a :class:`CameraParams` pytree,
so ``jax.vmap`` over it gives per-world cameras without recompiling.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "CameraConfig",
    "CameraParams",
    "Camera",
    "CameraObs",
    "Mesh",
    "DEFAULT_CAMERAS",
    "default_config",
    "resolve_config",
    "params_from_config",
    "look_at",
    "Chain",
    "chain_fk",
    "box_mesh",
    "capsule_mesh",
    "make",
    "for_scene",
    "depth_sigma",
    "project",
    "depth_buffer",
    "sense",
    "sense_env",
]


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """One scene's camera (host-side; :func:`params_from_config` gives the numbers).

    The pose uses MuJoCo's free-camera convention, so ``mujoco.MjvCamera`` with the same
    ``lookat``/``distance``/``azimuth``/``elevation`` and ``model.vis.global_.fovy = fovy``
    renders the same view (the tests compare against it).

    Attributes:
      azimuth: view direction about world z [deg]; -90 looks along -y.
      elevation: view direction above the horizontal [deg]; negative looks down.
      distance: optical centre to ``lookat`` [m].
      lookat: the point looked at [m]; ``None``: the scene's feedback points' start centroid.
      lookat_offset: added to ``lookat`` [m].
      fovy: vertical field of view [deg].
      width, height: image size [px]; the observed points' pixels are quantised at this size.
      buffer_width, buffer_height: depth-buffer size [px] (occlusion is decided at this size).
      depth_tol: visibility tolerance [m] (see the module docstring).
      near: near plane [m]; points and triangles closer than this are not seen.
      sigma0, sigma2, z_ref: depth noise σ_z = sigma0 + sigma2·(z - z_ref)² [m, 1/m, m].
      window: raster window per triangle [buffer px]; 0 derives it from the scene.
      rigid_scale: the grippers and the robot are drawn at 1/rigid_scale of the buffer's
        resolution (80 × 60 by default: ≈ 1 cm at 0.8 m, 4x cheaper) and widened to it; the
        buffer's sides must be multiples of it.
    """

    azimuth: float = -90.0
    elevation: float = -45.0
    distance: float = 0.8
    lookat: tuple | None = None
    lookat_offset: tuple = (0.0, 0.0, 0.0)
    fovy: float = 45.0
    width: int = 640
    height: int = 480
    buffer_width: int = 160
    buffer_height: int = 120
    depth_tol: float = 0.01
    near: float = 0.05
    sigma0: float = 1.2e-3
    sigma2: float = 1.9e-3
    z_ref: float = 0.4
    window: int = 0
    rigid_scale: int = 2

    def replace(self, **overrides: Any) -> "CameraConfig":
        unknown = set(overrides) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"unknown camera setting(s) {sorted(unknown)}; valid: "
                            f"{[f.name for f in dataclasses.fields(self)]}")
        return dataclasses.replace(self, **overrides)


# One camera per task, in front of the workspace and above it, facing the robot as the paper's
# camera did: the YuMi stands behind the object (its torso on the far side), so the arms and
# grippers come between the camera and the cloth only when they reach over it. Scenes whose
# grippers lie along x have the robot at -y (camera at +y looking along -y, azimuth -90); the
# folding towel's grippers lie along y with the robot at +x (camera at -x, azimuth 0).
DEFAULT_CAMERAS = {
    "rolled_towel": CameraConfig(azimuth=-90.0, elevation=-50.0, distance=0.75),
    "plastic_sheet": CameraConfig(azimuth=-90.0, elevation=-55.0, distance=0.7),
    "peg_in_hole_unstretchable": CameraConfig(azimuth=-90.0, elevation=-20.0, distance=0.7,
                                              lookat_offset=(0.0, 0.0, 0.03)),
    "peg_in_hole_stretchable": CameraConfig(azimuth=-90.0, elevation=-20.0, distance=0.7,
                                            lookat_offset=(0.0, 0.0, 0.03)),
    "towel_folding": CameraConfig(azimuth=0.0, elevation=-55.0, distance=0.8),
    "synthetic": CameraConfig(azimuth=-90.0, elevation=-30.0, distance=0.8),
}


def default_config(name: str, **overrides: Any) -> CameraConfig:
    """The default :class:`CameraConfig` of scene ``name`` (a generic one for unknown names)."""
    return DEFAULT_CAMERAS.get(name, CameraConfig()).replace(**overrides)


class CameraParams(NamedTuple):
    """The camera's numbers (a pytree; vmap over it for per-world cameras).

    Attributes:
      fx, fy, cx, cy: pinhole intrinsics in image pixels.
      R: (3, 3) camera → world rotation (columns: the camera's x right, y down, z forward axes).
      t: (3,) optical centre in the world [m].
      depth_tol: visibility tolerance [m].
      near: near plane [m].
      sigma0, sigma2, z_ref: depth noise σ_z = sigma0 + sigma2·(z - z_ref)² [m, 1/m, m].
    """

    fx: Any
    fy: Any
    cx: Any
    cy: Any
    R: Any
    t: Any
    depth_tol: Any
    near: Any
    sigma0: Any
    sigma2: Any
    z_ref: Any


class Mesh(NamedTuple):
    """A rigid triangle mesh in its owners' frames (host numpy).

    Attributes:
      verts: (V, 3) vertex positions in the frame of their owner [m].
      tris: (T, 3) vertex indices.
      owner: (V,) index of the rigid body (a gripper, or a body of the robot's chain) each
        vertex moves with.
    """

    verts: np.ndarray
    tris: np.ndarray
    owner: np.ndarray


class CameraObs(NamedTuple):
    """What the camera sees.

    Attributes:
      points: (N, 3) observed positions [m, world]: quantised pixel, noisy depth.
      visible: (N,) bool: in view and not occluded.
      depth: (buffer_height, buffer_width) float32 z-buffer [m along the optical axis]; ``inf``
        where nothing was drawn.
      uv: (N, 2) true image coordinates of the points [px] (before quantisation).
      z: (N,) true depth of the points [m].
      n_clipped: () int32, triangles drawn clipped to their raster window, or left out beyond a
        rigid size class's share of camera-facing triangles.
      n_culled: () int32, triangles dropped at the near plane.
    """

    points: jax.Array
    visible: jax.Array
    depth: jax.Array
    uv: jax.Array
    z: jax.Array
    n_clipped: jax.Array
    n_culled: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """The static camera of one scene (hash by identity: close over it or pass it static).

    Attributes:
      config: the :class:`CameraConfig` it was built from.
      params: default :class:`CameraParams` (numpy scalars/arrays).
      n_points: size of the point cloud it expects.
      triangles: (T, 3) int32 surface triangles, indices into the cloud (T may be 0).
      grippers: :class:`Mesh` of the grippers (owner = gripper index).
      robot_mesh: :class:`Mesh` of the robot's drawn geoms in their bodies' frames (owner =
        body index in ``robot_chain``), or None.
      robot_chain: the robot's :class:`Chain` (its kinematics), or None.
      robot: the scene's ``KinematicRobot`` (or None).
      window: (columns, rows) raster window of the surface triangles [buffer px].
      rigid_classes: the grippers' and robot's triangles in size classes, ``((tris (T_c, 3),
        (columns, rows), keep), ...)``: indices into the gripper vertices followed by the
        robot's, the class's raster window, how many camera-facing triangles it draws.
    """

    config: CameraConfig
    params: CameraParams
    n_points: int
    triangles: np.ndarray
    grippers: Mesh
    robot_mesh: Mesh | None
    robot_chain: Any
    robot: Any
    window: tuple
    rigid_classes: tuple

    @property
    def width(self) -> int:
        return self.config.width

    @property
    def height(self) -> int:
        return self.config.height

    @property
    def buffer_shape(self) -> tuple:
        return (self.config.buffer_height, self.config.buffer_width)


# ---------------------------------------------------------------------------------------------
# Poses and intrinsics.


def look_at(lookat, distance: float, azimuth: float, elevation: float):
    """``(R, t)`` of MuJoCo's free camera: camera → world rotation (OpenCV axes) and centre.

    MuJoCo's free camera looks along ``f = (cos e cos a, cos e sin a, sin e)`` with up
    ``(-sin e cos a, -sin e sin a, cos e)`` from ``lookat - distance·f``.
    """
    a, e = math.radians(azimuth), math.radians(elevation)
    f = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
    x = np.cross(f, up)
    R = np.stack([x, -up, f], axis=1)
    t = np.asarray(lookat, float) - distance * f
    return R, t


def params_from_config(cfg: CameraConfig, lookat=None, dtype=None) -> CameraParams:
    """:class:`CameraParams` of a config (``lookat`` fills ``cfg.lookat = None``)."""
    _check_config(cfg)
    centre = cfg.lookat if cfg.lookat is not None else lookat
    if centre is None:
        raise ValueError("the camera needs a lookat point: set CameraConfig.lookat=(x, y, z) [m]")
    centre = np.asarray(centre, float).reshape(3) + np.asarray(cfg.lookat_offset, float)
    R, t = look_at(centre, cfg.distance, cfg.azimuth, cfg.elevation)
    f = 0.5 * cfg.height / math.tan(math.radians(cfg.fovy) / 2)
    dt = np.dtype(dtype or jax.dtypes.canonicalize_dtype(jnp.float64))
    s = lambda v: np.asarray(v, dt)  # noqa: E731
    return CameraParams(fx=s(f), fy=s(f), cx=s(cfg.width / 2), cy=s(cfg.height / 2), R=s(R), t=s(t),
                        depth_tol=s(cfg.depth_tol), near=s(cfg.near), sigma0=s(cfg.sigma0),
                        sigma2=s(cfg.sigma2), z_ref=s(cfg.z_ref))


def _check_config(cfg: CameraConfig) -> None:
    for k in ("width", "height", "buffer_width", "buffer_height"):
        v = getattr(cfg, k)
        if not (isinstance(v, int) and v >= 1):
            raise ValueError(f"CameraConfig.{k} must be an int >= 1 [px], got {v!r}")
    if cfg.buffer_width > cfg.width or cfg.buffer_height > cfg.height:
        raise ValueError(f"the depth buffer ({cfg.buffer_width} x {cfg.buffer_height}) must not be "
                         f"larger than the image ({cfg.width} x {cfg.height})")
    if not 0 < cfg.fovy < 180:
        raise ValueError(f"CameraConfig.fovy must be in (0, 180) degrees, got {cfg.fovy}")
    for k in ("distance", "depth_tol", "near"):
        if not getattr(cfg, k) > 0:
            raise ValueError(f"CameraConfig.{k} must be > 0 [m], got {getattr(cfg, k)}")
    if cfg.sigma0 < 0 or cfg.sigma2 < 0:
        raise ValueError(f"depth noise sigma0, sigma2 must be >= 0, got {cfg.sigma0}, {cfg.sigma2}")
    if not (isinstance(cfg.rigid_scale, int) and cfg.rigid_scale >= 1
            and cfg.buffer_width % cfg.rigid_scale == 0 and cfg.buffer_height % cfg.rigid_scale == 0):
        raise ValueError(f"CameraConfig.rigid_scale must be an int >= 1 dividing the buffer size "
                         f"({cfg.buffer_width} x {cfg.buffer_height}), got {cfg.rigid_scale!r}")
    if not (isinstance(cfg.window, int) and cfg.window >= 0):
        raise ValueError(f"CameraConfig.window must be an int >= 0 (0: derived), got {cfg.window!r}")


def depth_sigma(params: CameraParams, z):
    """Std of the depth noise at depth ``z`` [m]: sigma0 + sigma2·(z - z_ref)²."""
    return params.sigma0 + params.sigma2 * (z - params.z_ref) ** 2


def project(params: CameraParams, points):
    """World points (..., 3) -> (uv (..., 2) image pixels, z (...,) depth [m], camera coords)."""
    R = jnp.asarray(params.R, points.dtype)
    Xc = (points - jnp.asarray(params.t, points.dtype)) @ R  # R^T (p - t), row-wise
    z = Xc[..., 2]
    zs = jnp.where(z > params.near, z, 1.0)
    u = params.fx * Xc[..., 0] / zs + params.cx
    v = params.fy * Xc[..., 1] / zs + params.cy
    return jnp.stack([u, v], -1), z, Xc


# ---------------------------------------------------------------------------------------------
# Rigid meshes.


def box_mesh(half, max_edge: float = 0.03):
    """``(verts (V, 3), tris (T, 3))`` of a box with half sizes ``half``, faces cut into cells
    no longer than ``max_edge`` [m] (small triangles fit the raster window)."""
    half = np.asarray(half, float)
    verts, tris = [], []
    for ax in range(3):
        u_ax, v_ax = [a for a in range(3) if a != ax]
        nu = max(1, int(math.ceil(2 * half[u_ax] / max_edge)))
        nv = max(1, int(math.ceil(2 * half[v_ax] / max_edge)))
        for sign in (-1.0, 1.0):
            base = len(verts)
            for i in range(nu + 1):
                for j in range(nv + 1):
                    p = np.zeros(3)
                    p[ax] = sign * half[ax]
                    p[u_ax] = -half[u_ax] + 2 * half[u_ax] * i / nu
                    p[v_ax] = -half[v_ax] + 2 * half[v_ax] * j / nv
                    verts.append(p)
            for i in range(nu):
                for j in range(nv):
                    a = base + i * (nv + 1) + j
                    b, c, d = a + 1, a + nv + 1, a + nv + 2
                    tris += [(a, b, d), (a, d, c)]
    verts = np.asarray(verts)
    return verts, _outward(verts, np.asarray(tris, np.int32))


def capsule_mesh(radius: float, half_length: float, n_around: int = 8, max_edge: float = 0.03):
    """A capsule along z (a sphere for ``half_length = 0``): an ``n_around``-gon prism, cut
    along its length into pieces no longer than ``max_edge`` [m], with a ring at 45° and a pole
    on each end. Its surface lies within r·(1 - cos(π/n)) (7.6 % of r at n = 8) of the capsule."""
    ang = 2 * np.pi * np.arange(n_around) / n_around
    ring = np.stack([np.cos(ang), np.sin(ang)], 1)
    n_len = max(1, int(math.ceil(2 * half_length / max_edge))) if half_length > 0 else 0
    zs = np.linspace(-half_length, half_length, n_len + 1) if n_len else np.array([0.0])
    c45 = math.cos(math.pi / 4)
    rings = [(-half_length - radius * c45, radius * c45)] + [(z, radius) for z in zs] + \
            [(half_length + radius * c45, radius * c45)]
    verts = [np.concatenate([r * ring, np.full((n_around, 1), z)], 1) for z, r in rings]
    verts = np.concatenate(verts + [np.array([[0, 0, -half_length - radius], [0, 0, half_length + radius]])])
    tris = []
    for k in range(len(rings) - 1):
        for i in range(n_around):
            a, b = k * n_around + i, k * n_around + (i + 1) % n_around
            tris += [(a, b, b + n_around), (a, b + n_around, a + n_around)]
    lo, hi = len(verts) - 2, len(verts) - 1
    last = (len(rings) - 1) * n_around
    for i in range(n_around):
        tris.append((lo, (i + 1) % n_around, i))
        tris.append((hi, last + i, last + (i + 1) % n_around))
    return verts, _outward(verts, np.asarray(tris, np.int32))


def _outward(verts: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Order each triangle of a convex shape centred at the origin counter-clockwise seen from
    outside (its normal (v1 - v0) x (v2 - v0) points away from the centre)."""
    v = verts[tris]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    flip = np.sum(n * v.mean(1), -1) < 0
    out = tris.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    return out


def _quat_mat(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _geom_mesh(gtype: int, size) -> tuple[np.ndarray, np.ndarray]:
    import mujoco

    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        return box_mesh(size[:3])
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return capsule_mesh(float(size[0]), float(size[1]))
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return capsule_mesh(float(size[0]), 0.0)
    raise ValueError(f"the camera draws box, capsule and sphere geoms; got geom type {gtype}")


def _merge(parts) -> Mesh:
    """Concatenate ``[(verts, tris, owner_index), ...]`` into one :class:`Mesh`."""
    vs, ts, os_, n = [], [], [], 0
    for v, t, o in parts:
        vs.append(v)
        ts.append(t + n)
        os_.append(np.full(len(v), o, np.int32))
        n += len(v)
    if not vs:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros((0,), np.int32))
    return Mesh(np.concatenate(vs), np.concatenate(ts).astype(np.int32), np.concatenate(os_))


def _body_geoms_mesh(model, body_ids) -> Mesh:
    """The geoms of bodies ``body_ids`` as one mesh in their body frames (owner = position in
    ``body_ids``)."""
    parts = []
    for k, b in enumerate(body_ids):
        for g in np.flatnonzero(model.geom_bodyid == b):
            v, t = _geom_mesh(int(model.geom_type[g]), model.geom_size[g])
            v = v @ _quat_mat(model.geom_quat[g]).T + model.geom_pos[g]
            parts.append((v, t, k))
    return _merge(parts)


# ---------------------------------------------------------------------------------------------
# Building the static camera.


def _extents_px(params: CameraParams, cfg: CameraConfig, tri_world: np.ndarray, scale: int = 1):
    """Bounding-box width and height in buffer pixels (1/scale of them) of triangles (T, 3, 3):
    two (T,) arrays (0 for triangles not wholly in front of the camera)."""
    if len(tri_world) == 0:
        return np.zeros(0), np.zeros(0)
    Xc = (tri_world - params.t) @ params.R
    z = Xc[..., 2]
    ok = np.all(z > cfg.near, axis=1)
    z = np.where(z > cfg.near, z, 1.0)
    sx, sy = cfg.buffer_width / cfg.width / scale, cfg.buffer_height / cfg.height / scale
    u = (params.fx * Xc[..., 0] / z + params.cx) * sx
    v = (params.fy * Xc[..., 1] / z + params.cy) * sy
    return np.where(ok, u.max(1) - u.min(1), 0.0), np.where(ok, v.max(1) - v.min(1), 0.0)


def _window(eu, ev, fixed: int = 0, margin: float = 2.0, cap: int = 48) -> tuple:
    """(columns, rows) of a raster window for triangles of extents ``eu``, ``ev`` [px]:
    ``margin`` times the largest at rest (stretch, closer poses) plus one for the pixel-centre
    rounding, or ``fixed`` × ``fixed``."""
    if fixed:
        return (fixed, fixed)
    e = (float(np.max(eu, initial=0.0)), float(np.max(ev, initial=0.0)))
    return tuple(int(min(cap, max(3, math.ceil(margin * x) + 1))) for x in e)


# Rigid triangles (grippers, robot) come in sizes from millimetres to centimetres: drawing all
# over one window sized for the largest wastes most of it, so they are drawn in size classes
# (equal counts, sorted by their size at rest), each with its own window. Rigid shapes do not
# stretch, so their margin is smaller than the cloth's.
_RIGID_CLASSES = 4
_RIGID_MARGIN = 1.5
# Closed convex shapes show the camera fewer than half of their faces: each class draws the
# first 60 % of its triangles that face the camera and are in view (more count as clipped).
_RIGID_KEEP = 0.6


def make(cfg: CameraConfig, *, n_points: int, triangles, gripper_mesh: Mesh, lookat=None,
         rest_points=None, rest_grippers=None, robot=None, dtype=None) -> Camera:
    """Build a :class:`Camera` (host-side, once per scene).

    Args:
      cfg: the :class:`CameraConfig`.
      n_points: size of the point cloud (the scene's vertices).
      triangles: (T, 3) surface triangles as indices into the cloud (T = 0: the points do not
        occlude, e.g. a rope without a surface).
      gripper_mesh: :class:`Mesh` of the grippers in their frames (owner = gripper index).
      lookat: fills ``cfg.lookat = None`` [m].
      rest_points: (n_points, 3) rest positions, to size the raster windows.
      rest_grippers: (n_grippers, 3) rest gripper positions, idem.
      robot: a ``fogpr_jax.sim.robot.KinematicRobot`` whose arm and gripper geoms are drawn
        (at ``robot.q0`` for the window sizes).
      dtype: dtype of the default params (JAX's default float).
    """
    params = params_from_config(cfg, lookat, dtype)
    tris = np.asarray(triangles, np.int32).reshape(-1, 3)
    if len(tris) and (tris.min() < 0 or tris.max() >= n_points):
        raise ValueError(f"triangles index a cloud of {n_points} points, got indices "
                         f"{tris.min()}..{tris.max()}")
    p64 = CameraParams(*[np.asarray(x, float) for x in params])
    # The rigid vertices (grippers, then robot) at rest, and their triangles.
    n_g = len(gripper_mesh.verts)
    g = np.zeros((int(gripper_mesh.owner.max(initial=-1)) + 1, 3)) if rest_grippers is None \
        else np.asarray(rest_grippers, float)
    rest_v = [gripper_mesh.verts + g[gripper_mesh.owner]]
    rigid_tris = [gripper_mesh.tris]
    robot_mesh, robot_chain = None, None
    if robot is not None:
        robot_mesh, robot_chain = _robot_mesh(robot)
        rest_v.append(_robot_rest_verts(robot_mesh, robot_chain, robot))
        rigid_tris.append(robot_mesh.tris + n_g)
    rigid_tris = np.concatenate(rigid_tris).astype(np.int32)
    eu, ev = _extents_px(p64, cfg, np.concatenate(rest_v)[rigid_tris], cfg.rigid_scale)
    classes = []
    if len(rigid_tris):
        order = np.argsort(np.maximum(eu, ev), kind="stable")
        for part in np.array_split(order, min(_RIGID_CLASSES, len(order))):
            classes.append((rigid_tris[np.sort(part)],
                            _window(eu[part], ev[part], cfg.window, _RIGID_MARGIN),
                            min(len(part), math.ceil(_RIGID_KEEP * len(part)) + 4)))
    if rest_points is not None and len(tris):
        win = _window(*_extents_px(p64, cfg, np.asarray(rest_points, float)[tris]), cfg.window)
    else:
        win = _window(np.zeros(1), np.zeros(1), cfg.window)
    return Camera(config=cfg, params=params, n_points=int(n_points), triangles=tris,
                  grippers=gripper_mesh, robot_mesh=robot_mesh, robot_chain=robot_chain,
                  robot=robot, window=win, rigid_classes=tuple(classes))


class Chain(NamedTuple):
    """A robot's kinematic tree for drawing it (host numpy, static): bodies in MuJoCo's order
    (parents first, the world body left out), at most one hinge or slide joint each.

    Attributes:
      parent: (nb,) index of each body's parent in this list (-1: the world).
      pos, rot: (nb, 3), (nb, 3, 3) body frame in its parent's at qpos0.
      jtype: (nb,) 0 none, 1 hinge, 2 slide.  jaxis, janchor: (nb, 3) in the body frame.
      jqadr: (nb,) qpos address of the joint (-1: none).  qpos0: (nq,) reference configuration.
      arm_adr: (14,) qpos addresses of the arm joints (the order of ``q``).
    """

    parent: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    jtype: np.ndarray
    jaxis: np.ndarray
    janchor: np.ndarray
    jqadr: np.ndarray
    qpos0: np.ndarray
    arm_adr: np.ndarray


def _chain(model, arm_adr) -> Chain:
    import mujoco

    nb = model.nbody - 1
    jtype = np.zeros(nb, np.int32)
    jaxis, janchor = np.zeros((nb, 3)), np.zeros((nb, 3))
    jqadr = np.full(nb, -1, np.int32)
    for b in range(1, model.nbody):
        n = int(model.body_jntnum[b])
        if n > 1:
            raise ValueError(f"body {b} has {n} joints; the camera's kinematics take one per body")
        if n == 1:
            j = int(model.body_jntadr[b])
            t = int(model.jnt_type[j])
            if t not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise ValueError(f"joint {j} is neither hinge nor slide")
            jtype[b - 1] = 1 if t == mujoco.mjtJoint.mjJNT_HINGE else 2
            jaxis[b - 1], janchor[b - 1] = model.jnt_axis[j], model.jnt_pos[j]
            jqadr[b - 1] = model.jnt_qposadr[j]
    return Chain(parent=model.body_parentid[1:].astype(np.int32) - 1, pos=model.body_pos[1:].copy(),
                 rot=np.stack([_quat_mat(q) for q in model.body_quat[1:]]), jtype=jtype, jaxis=jaxis,
                 janchor=janchor, jqadr=jqadr, qpos0=model.qpos0.copy(), arm_adr=np.asarray(arm_adr, np.int32))


def _axis_angle(axis, angle):
    """Rotation matrix about a unit ``axis`` (3,) by ``angle`` (Rodrigues)."""
    K = jnp.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], angle.dtype)
    return jnp.eye(3, dtype=angle.dtype) + jnp.sin(angle) * K + (1.0 - jnp.cos(angle)) * (K @ K)


def chain_fk(chain: Chain, q):
    """Body poses of a :class:`Chain` at arm joints ``q`` (14,) (other joints at qpos0), as
    MuJoCo's ``mj_kinematics``: ``(xpos (nb, 3), xmat (nb, 3, 3))`` in the robot's frame.

    A few hundred flops, unrolled over the bodies: far cheaper to compile than MJX's general
    kinematics (the test compares both against MuJoCo C)."""
    dt = q.dtype
    qpos = jnp.asarray(chain.qpos0, dt).at[np.asarray(chain.arm_adr)].set(q)
    xpos, xmat = [], []
    for b in range(len(chain.parent)):
        p = int(chain.parent[b])
        P_pos = jnp.zeros(3, dt) if p < 0 else xpos[p]
        P_mat = jnp.eye(3, dtype=dt) if p < 0 else xmat[p]
        pos = P_pos + P_mat @ jnp.asarray(chain.pos[b], dt)
        mat = P_mat @ jnp.asarray(chain.rot[b], dt)
        if chain.jtype[b]:
            adr = int(chain.jqadr[b])
            d = qpos[adr] - chain.qpos0[adr]
            axis = jnp.asarray(chain.jaxis[b], dt)
            if chain.jtype[b] == 1:  # hinge: rotate about the anchor
                anchor = pos + mat @ jnp.asarray(chain.janchor[b], dt)
                mat = mat @ _axis_angle(axis, d)
                pos = anchor - mat @ jnp.asarray(chain.janchor[b], dt)
            else:
                pos = pos + (mat @ axis) * d
        xpos.append(pos)
        xmat.append(mat)
    return jnp.stack(xpos), jnp.stack(xmat)


def _robot_model(robot):
    import mujoco

    from fogpr_jax.sim import yumi

    return mujoco.MjModel.from_xml_string(yumi.mjcf())


def _robot_mesh(robot) -> tuple[Mesh, Chain]:
    """The YuMi's arm and gripper geoms in their body frames (owner = body index in the chain);
    the torso is left out (it stands behind and below the workspace)."""
    import mujoco

    from fogpr_jax.sim import yumi

    m = _robot_model(robot)
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, yumi.TORSO_BODY)
    bodies = [b for b in range(1, m.nbody) if b != torso]
    mesh = _body_geoms_mesh(m, bodies)
    # owner: position in `bodies` -> index in the chain (body id - 1)
    owner = np.asarray(bodies, np.int32)[mesh.owner] - 1
    return mesh._replace(owner=owner), _chain(m, yumi.arm_qpos_adr(m))


def _robot_rest_verts(mesh: Mesh, chain: Chain, robot) -> np.ndarray:
    """World positions of the robot mesh's vertices at ``robot.q0`` (host; sizes the windows)."""
    xpos, xmat = (np.asarray(a) for a in chain_fk(chain, jnp.asarray(robot.q0, jnp.float64)))
    v = np.einsum("vij,vj->vi", xmat[mesh.owner], mesh.verts) + xpos[mesh.owner]
    return v @ np.asarray(robot.R, float).T + np.asarray(robot.t, float)


def for_scene(model, info, rest_points, name: str, config: CameraConfig | dict | None = None,
              robot=None, dtype=None) -> Camera:
    """The :class:`Camera` of a MuJoCo scene: its flex triangles and gripper geoms.

    Args:
      model: the scene's ``mujoco.MjModel`` (one flex, ``fogpr_jax.sim.scenes.build``).
      info: its ``SceneInfo``.
      rest_points: (n_points, 3) start vertex positions (the default ``lookat`` is the start
        centroid of the feedback points).
      name: the scene's name (picks :data:`DEFAULT_CAMERAS`).
      config: a :class:`CameraConfig`, or a mapping of its fields overriding the default.
      robot: the scene's ``KinematicRobot`` (its arms and grippers are drawn) or None.
    """
    import mujoco

    from fogpr_jax.sim import scenes

    cfg = resolve_config(name, config)
    if model.nflex != 1:
        raise ValueError(f"the camera expects one flex object in the scene, got {model.nflex}")
    if int(model.flex_dim[0]) == 2:
        adr, num = int(model.flex_elemdataadr[0]), int(model.flex_elemnum[0])
        tris = model.flex_elem[adr : adr + 3 * num].reshape(num, 3)
    elif int(model.flex_dim[0]) == 3:  # tetrahedra: draw all four faces
        adr, num = int(model.flex_elemdataadr[0]), int(model.flex_elemnum[0])
        tet = model.flex_elem[adr : adr + 4 * num].reshape(num, 4)
        tris = np.concatenate([tet[:, [0, 1, 2]], tet[:, [0, 1, 3]], tet[:, [0, 2, 3]], tet[:, [1, 2, 3]]])
    else:
        raise ValueError("the camera draws 2-D and 3-D flexes (triangles, tetrahedra)")
    tris = tris - int(model.flex_vertadr[0])
    bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in scenes.GRIPPER_NAMES]
    grip = _body_geoms_mesh(model, bodies)
    rest = np.asarray(rest_points, float)
    fb = rest[np.asarray(info.feedback_idx)]
    return make(cfg, n_points=info.n_points, triangles=tris, gripper_mesh=grip, lookat=fb.mean(0),
                rest_points=rest, rest_grippers=info.gripper_home, robot=robot, dtype=dtype)


def resolve_config(name: str, config) -> CameraConfig:
    """``config`` as a :class:`CameraConfig`: itself, the scene's default with a mapping's fields
    replaced, or the scene's default (None)."""
    if config is None:
        return default_config(name)
    if isinstance(config, CameraConfig):
        return config
    if isinstance(config, dict):
        return default_config(name, **config)
    raise TypeError(f"camera must be a CameraConfig, a mapping of its fields or None, got "
                    f"{type(config).__name__}")


# ---------------------------------------------------------------------------------------------
# The rasteriser and the sensor (pure JAX).


def _raster(Xc, tris, fx, fy, cx, cy, H: int, W: int, window: tuple, near, keep: int = 0):
    """Candidate pixels of triangles: ``(flat index (K·Pu·Pv,), depth, n_clipped, n_culled)``.

    ``Xc`` (V, 3) camera-frame vertices, ``tris`` (T, 3) indices; intrinsics at buffer size;
    ``window`` = (Pu columns, Pv rows). Rejected candidates get the index ``H·W`` (the
    scatter's dump slot). Float32: buffer pixels and depths need no more.

    ``keep`` > 0 (closed convex meshes with outward-facing triangles: the rigid shapes): only
    triangles facing the camera and in view are drawn (the back faces are always covered), the
    first ``keep`` of them (K = keep; T when 0); more than ``keep`` count as clipped.
    """
    Pu, Pv = window
    Xc = Xc.astype(jnp.float32)
    fx, fy, cx, cy, near = (jnp.asarray(a, jnp.float32) for a in (fx, fy, cx, cy, near))
    tv = Xc[jnp.asarray(tris)]  # (T, 3, 3)
    z = tv[..., 2]
    ahead = jnp.all(z > near, axis=1)
    zs = jnp.where(z > near, z, 1.0)
    lim = 1e6
    u = jnp.clip(fx * tv[..., 0] / zs + cx, -lim, lim)
    v = jnp.clip(fy * tv[..., 1] / zs + cy, -lim, lim)
    # Pixel (i, j) has its centre at (j + 1/2, i + 1/2): first/last centres inside the box.
    j0 = jnp.ceil(jnp.min(u, 1) - 0.5)
    j1 = jnp.floor(jnp.max(u, 1) - 0.5)
    i0 = jnp.ceil(jnp.min(v, 1) - 0.5)
    i1 = jnp.floor(jnp.max(v, 1) - 0.5)
    j0c, j1c = jnp.maximum(j0, 0), jnp.minimum(j1, W - 1)
    i0c, i1c = jnp.maximum(i0, 0), jnp.minimum(i1, H - 1)
    in_view = ahead & (j1c >= j0c) & (i1c >= i0c)
    if keep:
        n = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
        in_view = in_view & (jnp.sum(n * jnp.sum(tv, 1), -1) < 0)  # facing the camera (at 0)
    clipped = in_view & ((j1c - j0c + 1 > Pu) | (i1c - i0c + 1 > Pv))
    culled = ~ahead & jnp.any(z > near, axis=1)
    # Barycentrics and 1/z are affine in the image: w_k = a_k u + b_k v + c_k per triangle.
    u0, u1, u2 = u[:, 0], u[:, 1], u[:, 2]
    v0, v1, v2 = v[:, 0], v[:, 1], v[:, 2]
    area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
    ok_area = jnp.abs(area) > 1e-9
    inv = 1.0 / jnp.where(ok_area, area, 1.0)
    a0, b0 = -(v2 - v1) * inv, (u2 - u1) * inv
    c0 = ((v2 - v1) * u1 - (u2 - u1) * v1) * inv
    a1, b1 = -(v0 - v2) * inv, (u0 - u2) * inv
    c1 = ((v0 - v2) * u2 - (u0 - u2) * v2) * inv
    a2, b2, c2 = -a0 - a1, -b0 - b1, 1.0 - c0 - c1
    iz0, iz1, iz2 = 1.0 / zs[:, 0], 1.0 / zs[:, 1], 1.0 / zs[:, 2]
    A = a0 * iz0 + a1 * iz1 + a2 * iz2
    B = b0 * iz0 + b1 * iz1 + b2 * iz2
    C = c0 * iz0 + c1 * iz1 + c2 * iz2
    # Materialise the per-triangle numbers: else XLA fuses them into the per-pixel loop and
    # recomputes them (divisions included) for every candidate pixel (3-4x slower).
    coef = jax.lax.optimization_barrier(
        jnp.stack([a0, b0, c0, a1, b1, c1, a2, b2, c2, A, B, C, j0c, i0c,
                   (ok_area & in_view).astype(u.dtype)], -1))
    n_clip = jnp.sum(clipped, dtype=jnp.int32)
    if keep:  # the live triangles first (stable), then the first `keep` rows
        live = ok_area & in_view
        order = jnp.argsort(~live, stable=True)[:keep]
        coef = coef[order]
        n_clip = n_clip + jnp.maximum(jnp.sum(live, dtype=jnp.int32) - keep, 0)
    a0, b0, c0, a1, b1, c1, a2, b2, c2, A, B, C, j0c, i0c, live = (coef[:, k] for k in range(15))
    jj = j0c[:, None, None] + jnp.arange(Pu, dtype=u.dtype)[None, None, :]  # (T, 1, Pu)
    ii = i0c[:, None, None] + jnp.arange(Pv, dtype=u.dtype)[None, :, None]  # (T, Pv, 1)
    uc, vc = jj + 0.5, ii + 0.5
    e = lambda a, b, c: a[:, None, None] * uc + (b[:, None, None] * vc + c[:, None, None])  # noqa: E731
    eps = -1e-6
    inside = (e(a0, b0, c0) >= eps) & (e(a1, b1, c1) >= eps) & (e(a2, b2, c2) >= eps)
    iz = e(A, B, C)
    depth = 1.0 / jnp.where(iz > 0, iz, 1.0)
    keep = inside & (live > 0.5)[:, None, None] & (jj <= W - 1) & (ii <= H - 1) & (iz > 0)
    idx = jnp.where(keep, ii.astype(jnp.int32) * W + jj.astype(jnp.int32), H * W)
    return idx.reshape(-1), depth.reshape(-1), n_clip, jnp.sum(culled, dtype=jnp.int32)


def _check_inputs(cam: Camera, points, grippers, q):
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a sim.camera.Camera (sim.camera.make / for_scene), got "
                        f"{type(cam).__name__}")
    if points.ndim != 2 or points.shape != (cam.n_points, 3):
        raise ValueError(f"points must be (n_points, 3) = ({cam.n_points}, 3) metres, got "
                         f"{points.shape}; vmap over worlds for a batch")
    n_g = int(cam.grippers.owner.max()) + 1 if len(cam.grippers.owner) else 0
    if grippers.ndim != 2 or grippers.shape[-1] != 3 or grippers.shape[0] < n_g:
        raise ValueError(f"grippers must be (n_grippers, 3) metres with n_grippers >= {n_g}, got "
                         f"{grippers.shape}")
    if cam.robot is not None and (q is None or jnp.shape(q) != (14,)):
        raise ValueError(f"this camera draws the robot: q must be its (14,) joint angles, got "
                         f"{None if q is None else jnp.shape(q)}")


def depth_buffer(cam: Camera, params: CameraParams, points, grippers, q=None):
    """Rasterise the scene into the z-buffer.

    Args:
      cam: the static :class:`Camera`.
      params: :class:`CameraParams`.
      points: (n_points, 3) cloud [m] (the surface's vertices).
      grippers: (n_grippers, 3) gripper positions [m].
      q: (14,) robot joints when the camera draws the robot.
    Returns:
      ``(depth (buffer_height, buffer_width) [m], n_clipped, n_culled)``; ``inf`` = empty.
    """
    points = jnp.asarray(points)
    dt = points.dtype
    grippers = jnp.asarray(grippers, dt)
    _check_inputs(cam, points, grippers, q)
    H, W = cam.buffer_shape
    sx, sy = W / cam.width, H / cam.height
    fx, fy = params.fx * sx, params.fy * sy
    cx, cy = params.cx * sx, params.cy * sy
    R, t = jnp.asarray(params.R, dt), jnp.asarray(params.t, dt)
    to_cam = lambda p: (p - t) @ R  # noqa: E731
    parts = []
    if len(cam.triangles):
        parts.append(_raster(to_cam(points), cam.triangles, fx, fy, cx, cy, H, W, cam.window, params.near))
    # Rigid vertices: the grippers' (moved to the gripper positions), then the robot's (posed
    # by its kinematics at q); cam.rigid_classes index them in this order.
    gm = cam.grippers
    rigid_v = [jnp.asarray(gm.verts, dt) + grippers[jnp.asarray(gm.owner)]]
    if cam.robot is not None:
        rm, rb = cam.robot_mesh, cam.robot
        bp, bR = chain_fk(cam.robot_chain, jnp.asarray(q, dt))
        own = np.asarray(rm.owner)
        v = jnp.einsum("vij,vj->vi", bR[own], jnp.asarray(rm.verts, dt)) + bp[own]
        rigid_v.append(v @ jnp.asarray(rb.R, dt).T + jnp.asarray(rb.t, dt))
    buf = _scatter_min(parts, H, W)
    rigid = []
    if cam.rigid_classes:
        k = cam.config.rigid_scale
        Vc = to_cam(jnp.concatenate(rigid_v))
        for T, win, keep in cam.rigid_classes:
            rigid.append(_raster(Vc, T, fx / k, fy / k, cx / k, cy / k, H // k, W // k, win, params.near, keep))
        coarse = _scatter_min(rigid, H // k, W // k)
        buf = jnp.minimum(buf, jnp.repeat(jnp.repeat(coarse, k, axis=0), k, axis=1))
    zero = jnp.zeros((), jnp.int32)
    n_clip = sum((p[2] for p in parts + rigid), zero)
    n_cull = sum((p[3] for p in parts + rigid), zero)
    return buf, n_clip, n_cull


def _scatter_min(parts, H: int, W: int):
    """(H, W) z-buffer of raster candidates ``[(idx, depth, ...), ...]`` (one scatter-min)."""
    buf = jnp.full((H * W + 1,), jnp.inf, jnp.float32)
    if parts:
        buf = buf.at[jnp.concatenate([p[0] for p in parts])].min(jnp.concatenate([p[1] for p in parts]))
    return buf[:-1].reshape(H, W)


def sense(cam: Camera, params: CameraParams, key, points, grippers, q=None) -> CameraObs:
    """The camera's view of the scene: which points it sees and where it measures them.

    Args:
      cam: the static :class:`Camera`.
      params: :class:`CameraParams` (``cam.params`` for the scene's default).
      key: PRNG key (depth noise).
      points: (n_points, 3) true cloud [m].
      grippers: (n_grippers, 3) gripper positions [m].
      q: (14,) robot joints when the camera draws the robot.
    Returns:
      :class:`CameraObs`.
    """
    points = jnp.asarray(points)
    dt = points.dtype
    params = CameraParams(*[jnp.asarray(x, dt) for x in params])
    if params.R.shape[-2:] != (3, 3) or params.t.shape[-1:] != (3,):
        raise ValueError(f"CameraParams.R must be (3, 3) and t (3,), got {params.R.shape}, {params.t.shape}")
    depth, n_clip, n_cull = depth_buffer(cam, params, points, grippers, q)
    H, W = cam.buffer_shape
    uv, z, _ = project(params, points)
    in_img = (z > params.near) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & \
        (uv[:, 1] < cam.height)
    jb = jnp.clip(jnp.floor(uv[:, 0] * (W / cam.width)), 0, W - 1).astype(jnp.int32)
    ib = jnp.clip(jnp.floor(uv[:, 1] * (H / cam.height)), 0, H - 1).astype(jnp.int32)
    visible = in_img & (z <= depth[ib, jb].astype(dt) + params.depth_tol)
    z_obs = z + depth_sigma(params, z) * jax.random.normal(key, z.shape, dt)
    z_obs = jnp.maximum(z_obs, params.near)
    uq = jnp.floor(uv) + 0.5
    Xc = jnp.stack([(uq[:, 0] - params.cx) / params.fx * z_obs,
                    (uq[:, 1] - params.cy) / params.fy * z_obs, z_obs], -1)
    obs = Xc @ params.R.T + params.t
    # Out of view or behind the camera there is no pixel: keep the true point (masked anyway).
    obs = jnp.where(in_img[:, None], obs, points)
    return CameraObs(points=obs, visible=visible, depth=depth, uv=uv, z=z, n_clipped=n_clip,
                     n_culled=n_cull)


def sense_env(env, state, key, params: CameraParams | None = None) -> CameraObs:
    """:func:`sense` on a scene's state (``env.camera``, ``env.points``, grippers, robot joints)."""
    cam = getattr(env, "camera", None)
    if cam is None:
        raise ValueError(f"scene {getattr(env, 'name', env)!r} has no camera; load it with "
                         "fogpr_jax.sim.load(name, sensor='camera')")
    q = state.q if cam.robot is not None else None
    return sense(cam, cam.params if params is None else params, key, env.points(state), state.grippers, q)
