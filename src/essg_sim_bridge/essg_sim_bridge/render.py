"""Rendering with Open3D's RaycastingScene: RGB, metric depth and instance ids of a pinhole camera.

One triangle mesh per scene holds the room (floor, 4 walls, ceiling) and every object's shape;
each triangle knows its instance id (0 for the room) and material. One ray per pixel through
the pixel's centre; rays are cast in the camera's optical frame with a z component of 1, so
Open3D's hit distance ``t_hit`` *is* the depth along the optical axis. Shading: Lambertian
under a fixed ceiling light plus a headlight, times the material's procedural texture.

Conventions (ROS CameraInfo): pixel (u, v) has its centre at (u, v); ``cx = (W - 1) / 2``,
``cy = (H - 1) / 2``; ``fy = (H / 2) / tan(fov_v / 2)`` with ``fov_deg`` the *vertical* field
of view (AI2-THOR's ``fieldOfView`` convention), square pixels (``fx = fy``). Depth is float32
metres along the optical axis, NaN where a ray hits nothing (inside a room every ray hits a
wall, the floor or the ceiling). Instance image: uint16, object index (1-based, the order of
``Scene.objects``), 0 where the ray hit the room's structure or nothing.
Same scene, pose and settings give bit-identical images.
"""
from __future__ import annotations

import math
import struct
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from essg_graph.conversions import optical_rotation
from essg_sim_bridge.appearance import instance_appearance, planar_pattern_factor, seeded_rng, structure_appearance
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.layout import counter_bodies, stove_bodies
from essg_sim_bridge.scenes import Scene
from essg_sim_bridge.shapes import Parts, object_mesh

WALL_THICKNESS = 0.1
SUN = np.array([0.35, 0.2, 1.0]) / np.linalg.norm([0.35, 0.2, 1.0])  # light from the ceiling
AMBIENT, SUN_WEIGHT, HEAD_WEIGHT = 0.34, 0.30, 0.42
STRUCTURE_MATERIALS = ('floor', 'wall', 'ceiling', 'stove', 'carcass')


class RenderError(EssgSimBridgeError):
    """The renderer got an invalid camera or pose."""


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera on the agent: image size, vertical field of view, height and pitch."""

    width: int = 300
    height: int = 300
    fov_deg: float = 90.0          # vertical field of view (AI2-THOR convention)
    camera_height: float = 1.5     # metres above the floor
    pitch_deg: float = 0.0         # downward tilt (positive looks down, like AI2-THOR's horizon)

    def __post_init__(self) -> None:
        if not (isinstance(self.width, int) and isinstance(self.height, int)) or self.width < 1 or self.height < 1:
            raise RenderError(f'image size must be positive integers, got {self.width}x{self.height}')
        if not 1.0 <= self.fov_deg <= 170.0:
            raise RenderError(f'field of view {self.fov_deg} deg is outside 1..170')
        if not math.isfinite(self.camera_height) or not -89.0 <= self.pitch_deg <= 89.0:
            raise RenderError(f'invalid camera height {self.camera_height} or pitch {self.pitch_deg}')

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels), from the vertical field of view."""
        return (self.height / 2) / math.tan(math.radians(self.fov_deg) / 2)

    def intrinsics(self) -> np.ndarray:
        """The 3x3 pinhole matrix K."""
        f = self.focal
        return np.array([[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]])

    def optical_rays(self) -> np.ndarray:
        """(H, W, 3) float64 ray directions in the optical frame, z = 1."""
        k = self.intrinsics()
        u = (np.arange(self.width) - k[0, 2]) / k[0, 0]
        v = (np.arange(self.height) - k[1, 2]) / k[1, 1]
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1)


@dataclass
class SceneMesh:
    """The triangle soup of a scene with per-triangle instance ids and materials."""

    vertices: np.ndarray      # (N, 3) float32, map
    triangles: np.ndarray     # (M, 3) uint32
    instance: np.ndarray      # (M,) uint16
    material: np.ndarray      # (M,) int32 into the tables below
    colours: np.ndarray       # (K, 3) float32 in [0, 1]
    patterns: np.ndarray      # (K,) int16
    scales: np.ndarray        # (K,) float32

    @property
    def num_triangles(self) -> int:
        """Number of triangles."""
        return len(self.triangles)


def _box_mesh(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    p = Parts()
    p.box(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], 0)
    v, f, _ = p.arrays()
    return v, f


def structure_boxes(scene: Scene) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(material, lo, hi) of stoves, counter carcasses, the floor, the 4 walls (outside the extent), the ceiling,
    and a house's walls."""
    xmin, ymin, xmax, ymax = scene.extent
    z0, z1, w = scene.floor_z, scene.ceiling_z, WALL_THICKNESS
    extra = [(name, np.asarray(b.center) - np.asarray(b.size) / 2, np.asarray(b.center) + np.asarray(b.size) / 2)
             for name, boxes in (('stove', stove_bodies(scene)), ('carcass', counter_bodies(scene))) for b in boxes]
    return extra + [
        ('floor', np.array([xmin - w, ymin - w, z0 - w]), np.array([xmax + w, ymax + w, z0])),
        ('ceiling', np.array([xmin - w, ymin - w, z1]), np.array([xmax + w, ymax + w, z1 + w])),
        ('wall', np.array([xmin - w, ymin - w, z0 - w]), np.array([xmin, ymax + w, z1 + w])),
        ('wall', np.array([xmax, ymin - w, z0 - w]), np.array([xmax + w, ymax + w, z1 + w])),
        ('wall', np.array([xmin, ymin - w, z0 - w]), np.array([xmax, ymin, z1 + w])),
        ('wall', np.array([xmin, ymax, z0 - w]), np.array([xmax, ymax + w, z1 + w])),
    ] + [('wall', lo, hi) for lo, hi in scene.walls]   # a house's interior and exterior walls


def build_scene_mesh(scene: Scene) -> SceneMesh:
    """The scene's mesh: the room, then every object's shape (deterministic)."""
    verts, tris, inst, mats = [], [], [], []
    colours, patterns, scales = [], [], []
    count = 0
    structure = structure_appearance(scene.name, scene.room_type)
    for name in STRUCTURE_MATERIALS:
        colour, pattern, scale = structure[name]
        colours.append(colour)
        patterns.append(pattern)
        scales.append(scale)
    for name, lo, hi in structure_boxes(scene):
        v, f = _box_mesh(lo, hi)
        verts.append(v)
        tris.append(f + count)
        count += len(v)
        inst.append(np.zeros(len(f), np.uint16))
        mats.append(np.full(len(f), STRUCTURE_MATERIALS.index(name), np.int32))
    for obj in scene.objects:
        look = instance_appearance(scene.name, obj.object_id, obj.label)
        base = len(colours)
        colours.extend(look.colours)
        patterns.extend(look.patterns)
        scales.extend(look.scales)
        v, f, slots = object_mesh(scene, obj, seeded_rng('shape', scene.name, obj.object_id))
        if not len(f):
            continue
        verts.append(v)
        tris.append(f + count)
        count += len(v)
        inst.append(np.full(len(f), obj.index, np.uint16))
        mats.append(base + slots.astype(np.int32))
    return SceneMesh(vertices=np.concatenate(verts).astype(np.float32),
                     triangles=np.concatenate(tris).astype(np.uint32), instance=np.concatenate(inst),
                     material=np.concatenate(mats), colours=np.asarray(colours, np.float32),
                     patterns=np.asarray(patterns, np.int16), scales=np.asarray(scales, np.float32))


@dataclass
class Frame:
    """What the renderer produces for one camera pose."""

    rgb: np.ndarray          # (H, W, 3) uint8
    depth: np.ndarray        # (H, W) float32 metres along the optical axis, NaN = no hit
    instances: np.ndarray    # (H, W) uint16, 0 = structure or nothing


_VIEW_CACHE = 8                  # camera orientations kept (all renderers together)
_views: OrderedDict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()
_views_lock = threading.Lock()
_local = threading.local()       # per thread: the work buffers of the last image size


class _Workspace:
    """Preallocated per-pixel buffers of one image size (fresh arrays are mostly page faults)."""

    def __init__(self, n: int):
        self.n = n
        self.rays = np.empty((n, 6), np.float32)     # origin, direction: what cast_rays reads
        self.rays_dirs: tuple | None = None          # the view whose directions ``rays`` holds
        self.tri = np.empty(n, np.int64)
        self.normals = np.empty((3, n), np.float32)  # planar
        self.f = np.empty((5, n), np.float32)        # float scratch rows
        self.mask = np.empty((2, n), bool)
        self.rgb = np.empty((3, n), np.float32)
        self.rgb8 = np.empty((3, n), np.uint8)


def _workspace(n: int) -> _Workspace:
    ws = getattr(_local, 'workspace', None)
    if ws is None or ws.n != n:
        ws = _local.workspace = _Workspace(n)
    return ws


class Renderer:
    """Ray-casts one scene mesh from any camera pose (thread count 0: Open3D's default, all cores).

    Per camera it keeps the optical ray table; per orientation (yaw, pitch) the map-frame ray
    directions (a small LRU shared by the renderers of one camera: the simulator's viewpoints
    have 4 headings), so a render mostly just sets the camera position before casting. Shading
    works on planar (N,) arrays in preallocated buffers. Every pixel gets the same float32
    operations, in the same order, as the plain (N, 3) formulation; images are bit-identical to it.
    """

    def __init__(self, mesh: SceneMesh, camera: CameraConfig = CameraConfig(), *, threads: int = 0):
        import cv2  # noqa: PLC0415  heavy: OpenCV (its merge is an exact interleaving copy)
        import open3d as o3d  # noqa: PLC0415  heavy: open3d
        self.mesh, self.camera, self.threads = mesh, camera, int(threads)
        self._o3d, self._cv2 = o3d, cv2
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        self._scene.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.triangles))
        self._n = camera.width * camera.height
        self._inv_norm = (1.0 / np.linalg.norm(camera.optical_rays().reshape(-1, 3), axis=1)).astype(np.float32)
        # per-triangle material attributes, gathered once per pixel (colour planar: (3, M))
        self._tri_colour = np.ascontiguousarray(mesh.colours.astype(np.float32)[mesh.material].T)
        self._tri_pattern = mesh.patterns[mesh.material]
        self._tri_scale = mesh.scales.astype(np.float32)[mesh.material]
        self._sun = tuple(np.float32(c) for c in SUN)

    def _view(self, yaw: float, pitch: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The unit-free map directions (N,) x 3 of every pixel's ray at this orientation."""
        cam = self.camera
        key = (cam.width, cam.height, struct.pack('<ddd', cam.fov_deg, yaw, pitch))  # exact bits: -0.0 != 0.0
        with _views_lock:
            dirs = _views.get(key)
            if dirs is not None:
                _views.move_to_end(key)
                return dirs
        rays = cam.optical_rays().reshape(-1, 3)
        u, v = rays[:, 0].astype(np.float32), rays[:, 1].astype(np.float32)
        rot = optical_rotation(yaw, pitch).astype(np.float32)
        out = []
        for k in range(3):       # optical (u, v, 1) -> map: u * right + v * down + forward
            d = u * rot[k, 0]
            d += v * rot[k, 1]
            d += rot[k, 2]
            d.flags.writeable = False
            out.append(d)
        dirs = tuple(out)
        with _views_lock:
            _views[key] = dirs
            while len(_views) > _VIEW_CACHE:
                _views.popitem(last=False)
        return dirs

    def render(self, position, yaw: float, pitch: float | None = None) -> Frame:
        """The frame of a camera at ``position`` (map) with heading ``yaw`` and downward ``pitch`` (radians)."""
        position = np.asarray(position, float)
        pitch = math.radians(self.camera.pitch_deg) if pitch is None else float(pitch)
        if position.shape != (3,) or not np.all(np.isfinite(position)) or not math.isfinite(yaw):
            raise RenderError(f'invalid camera pose: position {position.tolist()}, yaw {yaw}')
        dirs = self._view(float(yaw), pitch)
        ws = _workspace(self._n)
        if ws.rays_dirs is not dirs:
            for k in range(3):
                ws.rays[:, 3 + k] = dirs[k]
            ws.rays_dirs = dirs
        origin = position.astype(np.float32)
        # the origin columns: x and y as one 8-byte word per row (a bit copy), then z
        ws.rays.view(np.uint64)[:, 0] = origin[:2].view(np.uint64)[0]
        ws.rays[:, 2] = origin[2]
        # from_numpy shares the buffer: no copy of the rays
        hits = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(ws.rays), nthreads=self.threads)
        return self._shade(ws, origin, dirs, hits['t_hit'].numpy(), hits['primitive_ids'].numpy(),
                           hits['primitive_normals'].numpy())

    def _shade(self, ws: _Workspace, origin, dirs, t, prim, normals) -> Frame:
        h, w = self.camera.height, self.camera.width
        hit = np.isfinite(t, out=ws.mask[0])
        all_hit = bool(hit.all())
        tri = ws.tri
        if all_hit:
            tri[:] = prim
            tt = t
        else:
            np.copyto(tri, np.where(hit, prim, 0))
            tt = np.where(hit, t, 0.0)
        instances = self.mesh.instance.take(tri)
        nx, ny, nz = ws.normals
        np.copyto(ws.normals, normals.T)
        inv = self._inv_norm
        dx, dy, dz = dirs
        f = ws.f
        # cos_view = normals . unit direction, facing_sun = normals . SUN, summed as np.einsum sums:
        # ((0 + x) + y) + z in float32 (the 0 + makes a -0 +0, as einsum's zeroed accumulator does)
        cos_view, facing_sun, light, tmp, unit = f[0], f[1], f[2], f[3], f[4]
        np.multiply(dx, inv, out=unit)
        np.multiply(nx, unit, out=cos_view)
        cos_view += 0.0
        np.multiply(dy, inv, out=unit)
        cos_view += np.multiply(ny, unit, out=tmp)
        np.multiply(dz, inv, out=unit)
        cos_view += np.multiply(nz, unit, out=tmp)
        sx, sy, sz = self._sun
        np.multiply(nx, sx, out=facing_sun)
        facing_sun += 0.0
        facing_sun += np.multiply(ny, sy, out=tmp)
        facing_sun += np.multiply(nz, sz, out=tmp)
        # the normal that faces the camera is -sign(cos_view) * normal
        np.copyto(light, facing_sun)
        np.negative(facing_sun, out=light, where=np.greater(cos_view, 0, out=ws.mask[1]))
        np.clip(light, 0, None, out=light)
        light *= SUN_WEIGHT
        light += AMBIENT
        np.abs(cos_view, out=tmp)
        tmp *= HEAD_WEIGHT
        light += tmp
        np.minimum(tt, 8.0, out=tmp)
        tmp *= 0.035
        np.subtract(1.0, tmp, out=tmp)
        light *= tmp
        # textures, on the textured pixels only (a sixth of them, typically; plain is pattern 0)
        pattern = self._tri_pattern.take(tri)
        if not all_hit:
            pattern[~hit] = 0
        idx = np.flatnonzero(pattern)
        if len(idx):
            t_tex = tt.take(idx)
            xyz = tuple(o + d.take(idx) * t_tex for o, d in zip(origin, dirs))   # hit points: origin + dir * t
            light[idx] *= planar_pattern_factor(pattern.take(idx), self._tri_scale.take(tri.take(idx)), xyz,
                                                tuple(ws.normals.take(idx, axis=1)))
        light *= 255.0
        rgb = ws.rgb
        np.take(self._tri_colour, tri, axis=1, out=rgb, mode='clip')     # (3, N); tri is in range
        rgb *= light
        rgb += 0.5
        if not all_hit:
            rgb[:, ~hit] = 0.0
            instances[~hit] = 0
        np.clip(rgb, 0, 255, out=rgb)
        np.copyto(ws.rgb8, rgb, casting='unsafe')                        # = rgb.astype(np.uint8)
        r, g, b = (c.reshape(h, w) for c in ws.rgb8)
        depth = t if all_hit else np.where(hit, t, np.nan)
        return Frame(rgb=self._cv2.merge((r, g, b)), depth=depth.astype(np.float32, copy=False).reshape(h, w),
                     instances=instances.reshape(h, w))
