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
from dataclasses import dataclass

import numpy as np

from essg_graph.conversions import optical_rotation
from essg_sim_bridge.appearance import instance_appearance, pattern_factor, seeded_rng, structure_appearance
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
    """(material, lo, hi) of stoves, counter carcasses, the floor, the 4 walls (outside the extent), the ceiling."""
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
    ]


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


class Renderer:
    """Ray-casts one scene mesh from any camera pose (thread count 0: Open3D's default, all cores)."""

    def __init__(self, mesh: SceneMesh, camera: CameraConfig = CameraConfig(), *, threads: int = 0):
        import open3d as o3d  # noqa: PLC0415  heavy: open3d
        self.mesh, self.camera, self.threads = mesh, camera, int(threads)
        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        self._scene.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.triangles))
        rays = camera.optical_rays().reshape(-1, 3)
        self._u = rays[:, 0:1].astype(np.float32)
        self._v = rays[:, 1:2].astype(np.float32)
        self._inv_norm = (1.0 / np.linalg.norm(rays, axis=1)).astype(np.float32)[:, None]
        self._rays = np.empty((len(rays), 6), np.float32)
        # per-triangle material attributes: one gather per pixel instead of two
        self._tri_colour = mesh.colours.astype(np.float32)[mesh.material]
        self._tri_pattern = mesh.patterns[mesh.material]
        self._tri_scale = mesh.scales.astype(np.float32)[mesh.material]
        self._sun = SUN.astype(np.float32)

    def render(self, position, yaw: float, pitch: float | None = None) -> Frame:
        """The frame of a camera at ``position`` (map) with heading ``yaw`` and downward ``pitch`` (radians)."""
        position = np.asarray(position, float)
        pitch = math.radians(self.camera.pitch_deg) if pitch is None else float(pitch)
        if position.shape != (3,) or not np.all(np.isfinite(position)) or not math.isfinite(yaw):
            raise RenderError(f'invalid camera pose: position {position.tolist()}, yaw {yaw}')
        rot = optical_rotation(yaw, pitch).astype(np.float32)
        # optical (u, v, 1) -> map: u * right + v * down + forward (numpy's float32 (N, 3) @ (3, 3)
        # is several times slower than these three broadcasts)
        dirs = self._u * rot[:, 0]
        dirs += self._v * rot[:, 1]
        dirs += rot[:, 2]
        self._rays[:, :3] = position
        self._rays[:, 3:] = dirs
        # from_numpy shares the buffer: no copy of the rays
        hits = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(self._rays), nthreads=self.threads)
        return self._shade(position.astype(np.float32), dirs, hits['t_hit'].numpy(),
                           hits['primitive_ids'].numpy(), hits['primitive_normals'].numpy())

    def _shade(self, position, dirs, t, prim, normals) -> Frame:
        h, w = self.camera.height, self.camera.width
        hit = np.isfinite(t)
        all_hit = bool(hit.all())
        tri = prim.astype(np.int64) if all_hit else np.where(hit, prim, 0).astype(np.int64)
        tt = t if all_hit else np.where(hit, t, 0.0).astype(np.float32)
        instances = self.mesh.instance[tri]
        dn = dirs * self._inv_norm
        cos_view = np.einsum('ij,ij->i', normals, dn)
        facing_sun = np.einsum('ij,j->i', normals, self._sun)
        # the normal that faces the camera is -sign(cos_view) * normal
        light = AMBIENT + SUN_WEIGHT * np.clip(np.where(cos_view > 0, -facing_sun, facing_sun), 0, None) \
            + HEAD_WEIGHT * np.abs(cos_view)
        light *= 1.0 - 0.035 * np.minimum(tt, 8.0)
        points = position + dirs * tt[:, None]
        tex = pattern_factor(self._tri_pattern[tri], self._tri_scale[tri], points, normals)
        rgb = self._tri_colour[tri] * (light * tex * 255.0)[:, None] + 0.5
        if not all_hit:
            rgb[~hit] = 0.0
            instances = np.where(hit, instances, 0).astype(np.uint16)
        depth = np.where(hit, t, np.nan).astype(np.float32).reshape(h, w)
        rgb = np.clip(rgb, 0, 255).astype(np.uint8).reshape(h, w, 3)
        return Frame(rgb=rgb, depth=depth, instances=instances.reshape(h, w))
