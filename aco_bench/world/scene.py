"""The pybullet camera world of a town: static meshes, pooled SUMO actors, signal lamps, weather.

:class:`TownScene` owns one pybullet client (DIRECT mode, its id passed to every call, so several
scenes can live in one process). Per step the environment calls :meth:`TownScene.update` with the
ego pose, the SUMO actors and the traffic-light states, then :meth:`TownScene.render`.

Where the time goes (measured, see docs/CAMERA_PERF.md): TinyRenderer pays per triangle
(~0.2 µs even off screen), per pixel of each triangle's screen bounding box (~0.04 µs) and per
shaded pixel (~0.12 µs), hardly per body. Hence:

- static geometry is merged into one textured mesh per 50 m tile and layer (see
  :mod:`aco_bench.world.meshes`); tiles outside the view wedge or beyond :data:`CULL_M` are
  switched off (alpha 0: TinyRenderer skips such bodies outright) and far geometry fades into the
  sky before it is culled, so nothing pops in; layers are created road → walk → building, and the
  building layer once per :data:`ORDERS` headings near-to-far, so hidden pixels fail the depth
  test before they are shaded;
- the ground is not geometry: the post-processing paints it where nothing was drawn;
- actors use pooled bodies (hidden with alpha 0 when not needed, created only when the pool of
  that size runs dry), moved only when their pose changed, culled by distance and view wedge;
- sky, ground, fog, wet-road reflections, lamp glow and rain are a few vectorised numpy/OpenCV
  operations on the colour, depth and segmentation buffers (~0.25–0.4 ms).
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Mapping, Sequence

import cv2
import numpy as np
import pybullet as p

from aco_bench.errors import ConfigError, SimulatorError
from aco_bench.paths import cache_root
from aco_bench.utils.io import atomic_path, atomic_write_json, atomic_write_text, content_hash, file_hash
from aco_bench.world import meshes
from aco_bench.world.camera import (CameraConfig, camera_frame, gl_list, horizontal_half_fov, pixel_rays,
                                    projection_matrix, view_matrix)
from aco_bench.world.meshes import SCENE_RECIPE, TILE_SIZE, SignalHead
from aco_bench.world.network import TownNetwork
from aco_bench.world.types import ActorState, Pose2D
from aco_bench.world.weather import WeatherSpec

Renderer = Literal["tiny", "egl"]
RENDERER_NAMES = {"tiny": "pybullet-tiny", "egl": "pybullet-egl"}

CULL_M = 150.0  # [m] static tiles, vehicles and lamps farther than this are not drawn
PEDESTRIAN_CULL_M = 60.0  # [m] pedestrians farther than this are not drawn
CULL_MARGIN = math.radians(4.0)  # [rad] added to the half field of view when culling
ORDERS = 8  # headings for which the building layer is stored near-to-far (see _load_tiles)
FADE_FROM = 0.62  # fraction of CULL_M where the distance fade into the sky starts
LAMP_VISOR = math.radians(50.0)  # [rad] a lit lamp is visible within this angle of its facing

# segmentation classes (per body)
SKY, ROAD, OTHER, LAMP = 0, 1, 2, 3

LAMP_RGB = {"red": (255, 50, 40), "yellow": (255, 200, 30), "green": (60, 255, 120)}
#: SUMO signal characters → lit lamp (None = dark). 'u' is red-yellow (shown as yellow),
#: 's' the stop-sign state (red); 'o'/'O' switched off/blinking: dark.
STATE_LAMP: dict[str, str | None] = {
    "G": "green", "g": "green", "y": "yellow", "Y": "yellow", "u": "yellow",
    "r": "red", "R": "red", "s": "red", "o": None, "O": None,
}

GLASS = (0.16, 0.18, 0.22, 1.0)
TYRE = (0.08, 0.08, 0.08, 1.0)
TAIL = (0.62, 0.06, 0.05, 1.0)  # rear lights band
SKIN = [(0.87, 0.70, 0.58), (0.62, 0.45, 0.34), (0.42, 0.30, 0.22), (0.95, 0.80, 0.68)]
TROUSERS = [(0.16, 0.18, 0.28), (0.12, 0.12, 0.12), (0.35, 0.33, 0.30), (0.25, 0.30, 0.45)]
SHIRTS = [(0.75, 0.20, 0.18), (0.20, 0.40, 0.70), (0.90, 0.85, 0.75), (0.25, 0.55, 0.30),
          (0.85, 0.60, 0.15), (0.45, 0.30, 0.55), (0.15, 0.15, 0.17), (0.80, 0.45, 0.55)]

_PANO_RES = 0.5  # [deg] sky panorama cell
_PANO_EL0 = -10.0  # [deg] lowest elevation of the panorama
_PANO_W = int(360 / _PANO_RES)
_PANO_H = int((90 - _PANO_EL0) / _PANO_RES) + 1
_RAIN_LAYERS = 4


# --------------------------------------------------------------------------- EGL
def _egl_plugin_path() -> str | None:
    spec = importlib.util.find_spec("eglRenderer")
    return spec.origin if spec is not None and spec.origin else None


_EGL_PROBE = r"""
import sys, pybullet as p
c = p.connect(p.DIRECT)
if p.loadPlugin(sys.argv[1], "_eglRendererPlugin", physicsClientId=c) < 0:
    print("EGL_FAIL loadPlugin returned an error"); sys.exit(3)
v = p.createVisualShape(p.GEOM_BOX, halfExtents=[1, 1, 1], rgbaColor=[1, 0, 0, 1], physicsClientId=c)
p.createMultiBody(0, -1, v, basePosition=[0, 5, 1], physicsClientId=c)
view = p.computeViewMatrix([0, 0, 1], [0, 5, 1], [0, 0, 1])
proj = p.computeProjectionMatrixFOV(60, 1.0, 0.1, 100)
img = p.getCameraImage(32, 32, view, proj, renderer=p.ER_BULLET_HARDWARE_OPENGL, physicsClientId=c)[2]
import numpy as np
rgb = np.asarray(img, dtype=np.uint8).reshape(32, 32, 4)
print("EGL_OK" if rgb[16, 16, 0] > 100 and rgb[16, 16, 1] < 80 else "EGL_FAIL blank image")
"""


def check_egl(timeout_s: float = 120.0) -> None:
    """Raise SimulatorError unless pybullet's EGL renderer loads *and* draws on this machine.

    Probed in a child process because the plugin calls ``exit()`` when EGL cannot start, which
    would end the caller's process instead of raising.
    """
    path = _egl_plugin_path()
    if path is None:
        raise SimulatorError("renderer 'egl' requested but pybullet's eglRenderer plugin is not installed; "
                             "use renderer 'tiny' (the CPU TinyRenderer)")
    try:
        proc = subprocess.run([sys.executable, "-c", _EGL_PROBE, path], capture_output=True, text=True,
                              timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise SimulatorError(
            f"renderer 'egl' requested but the EGL probe did not finish in {timeout_s:.0f} s") from None
    if proc.returncode != 0 or "EGL_OK" not in proc.stdout:
        tail = " | ".join((proc.stdout + proc.stderr).strip().splitlines()[-3:])
        raise SimulatorError("renderer 'egl' requested but pybullet's EGL renderer cannot start on this machine "
                             f"(exit code {proc.returncode}: {tail}); use renderer 'tiny' (the CPU TinyRenderer)")


# --------------------------------------------------------------------------- static cache
@dataclass(frozen=True)
class StaticScene:
    """Cached static meshes of a town: folder, tile meshes, atlas texture, building count."""

    folder: Path
    tiles: list[meshes.TileMesh]
    atlas_png: Path
    n_buildings: int


def static_cache_key(network: TownNetwork, seed: int) -> str:
    """Cache key: the network file's bytes, the geometry recipe, tile size and seed."""
    return content_hash({"recipe": SCENE_RECIPE, "net": file_hash(network.net_file), "seed": int(seed),
                         "tile": TILE_SIZE, "pieces": [meshes.ROAD_PIECE, meshes.WALK_PIECE, meshes.POLY_EDGE]})


def build_static_scene(network: TownNetwork, seed: int = 0, cache_dir: Path | None = None) -> StaticScene:
    """Build (or reuse) ``<cache>/scenes/<key>/``: one ``.obj`` per tile and layer, the atlas texture and a manifest.

    Every file is written atomically and the manifest last, so a folder with a manifest is complete.
    """
    folder = (cache_dir or cache_root()) / "scenes" / static_cache_key(network, seed)
    manifest = folder / "manifest.json"
    if manifest.is_file():
        try:
            data = json.loads(manifest.read_text())
            tiles = [meshes.TileMesh(t["key"], t["layer"], t["file"], t["n_tris"], tuple(t["bounds"]))
                     for t in data["tiles"]]
            if all((folder / t.file).is_file() for t in tiles) and (folder / data["atlas"]).is_file() \
                    and (folder / meshes.MTL_FILE).is_file():
                return StaticScene(folder, tiles, folder / data["atlas"], int(data["n_buildings"]))
        except (OSError, ValueError, KeyError, TypeError):
            pass  # unreadable or partial: rebuild below
    geo = meshes.build_town_geometry(network, seed)
    arrays = geo.arrays
    tiles = []
    for (ix, iy, layer), idx in sorted(meshes.split_tiles(arrays).items()):
        name = f"{meshes.LAYERS[layer]}_{ix}_{iy}"
        tris = arrays["tris"][idx]
        atomic_write_text(folder / f"{name}.obj", meshes.obj_text(tris, arrays["uv"][idx]))
        lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
        tiles.append(meshes.TileMesh(f"{ix}_{iy}", meshes.LAYERS[layer], f"{name}.obj", int(len(idx)),
                                     tuple(float(v) for v in (*lo, *hi))))
    png = folder / "atlas.png"
    with atomic_path(png) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(arrays["texture"], cv2.COLOR_RGB2BGR)):
            raise SimulatorError(f"could not write {png}")
    # the material that every tile .obj uses: both pybullet renderers load map_Kd textures
    atomic_write_text(folder / meshes.MTL_FILE, f"newmtl atlas\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {png.name}\n")
    atomic_write_json(manifest, {"recipe": SCENE_RECIPE, "atlas": png.name, "n_buildings": geo.n_buildings,
                                 "tiles": [t.__dict__ | {"bounds": list(t.bounds)} for t in tiles]})
    return StaticScene(folder, tiles, png, geo.n_buildings)


# --------------------------------------------------------------------------- helpers
def _quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _pick(options: Sequence, key: str, salt: str) -> object:
    return options[zlib.crc32(f"{salt}:{key}".encode()) % len(options)]


@dataclass
class _Body:
    """A pooled actor: one or more pybullet bodies moved together (``uids``), of one size ``key``."""

    uids: list[int]
    key: tuple
    pose: tuple[float, float, float, float] | None = None


def _smooth_noise(rng: np.random.Generator, size: int, octaves: Sequence[int]) -> np.ndarray:
    """(size, size) float32 value noise in [0, 1], periodic-ish, from seeded random grids."""
    out = np.zeros((size, size), np.float32)
    total = 0.0
    for i, cells in enumerate(octaves):
        grid = rng.random((cells + 3, cells + 3)).astype(np.float32)
        up = cv2.resize(grid, (size * (cells + 3) // cells, size * (cells + 3) // cells), interpolation=cv2.INTER_CUBIC)
        off = size // cells
        amp = 0.5 ** i
        out += amp * up[off:off + size, off:off + size]
        total += amp
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


# --------------------------------------------------------------------------- the scene
class TownScene:
    """A town's camera world in its own pybullet client.

    ``seed`` fixes the look of the town (buildings, trees, colours) and keys the rain streaks;
    keep it fixed per town (like a CARLA map) and pass an episode seed to :meth:`reset`.
    ``renderer``: ``'tiny'`` (CPU TinyRenderer, default, deterministic) or ``'egl'`` (pybullet's
    EGL plugin; SimulatorError if it cannot start here — there is no silent fallback).
    """

    def __init__(self, network: TownNetwork, camera: CameraConfig | None = None, renderer: Renderer = "tiny",
                 seed: int = 0, *, cache_dir: Path | None = None, weather: WeatherSpec | None = None):
        self._client: int | None = None
        if renderer not in RENDERER_NAMES:
            raise ConfigError(f"unknown renderer '{renderer}'; known renderers: {', '.join(RENDERER_NAMES)}")
        self.network = network
        self.camera = camera or CameraConfig()
        self.renderer = renderer
        self.renderer_name = RENDERER_NAMES[renderer]
        self.seed = int(seed)
        if renderer == "egl":
            check_egl()
        static = build_static_scene(network, self.seed, cache_dir)  # may raise ConfigError naming a lane
        self.n_buildings = static.n_buildings
        self.heads: list[SignalHead] = meshes.signal_heads(network)
        self._client = p.connect(p.DIRECT)
        try:
            self._setup(static, weather)
        except BaseException:
            self.close()
            raise

    def _setup(self, static: "StaticScene", weather: WeatherSpec | None) -> None:
        c = self.client_id
        renderer = self.renderer
        self._pb_renderer = p.ER_TINY_RENDERER
        if renderer == "egl":
            # must be loaded right after connecting, or every image comes back blank
            path = _egl_plugin_path()
            if path is None or p.loadPlugin(path, "_eglRendererPlugin", physicsClientId=c) < 0:
                raise SimulatorError("renderer 'egl' requested but pybullet could not load its EGL plugin")
            self._pb_renderer = p.ER_BULLET_HARDWARE_OPENGL
        self._cls: dict[int, int] = {}
        self._free: dict[tuple, list[_Body]] = {}
        self._assigned: dict[str, _Body] = {}
        self._lamp_bodies: list[int] = []
        self._lamp_state: list[str | None] = []  # colour per head from the last SUMO state (None = dark)
        self._lamp_shown: list[str | None] = []  # what is drawn (None also when culled)
        self._frame = 0
        self._episode = 0
        self._ego = Pose2D(0.0, 0.0, 0.0)
        self.timings = {"update": 0.0, "pybullet": 0.0, "post": 0.0, "frames": 0.0}
        # creation order = TinyRenderer's drawing order: things in front first
        self._orders = ORDERS
        self._create_lamps(static.folder)
        self._load_tiles(static)
        self._proj = gl_list(projection_matrix(self.camera))
        self._half_fov = horizontal_half_fov(self.camera) + CULL_MARGIN
        self._precompute_camera()
        self._rebuild_luts()
        self._weather_cache: dict[WeatherSpec, tuple[np.ndarray, np.ndarray | None]] = {}
        self.weather = weather or WeatherSpec(name="default", split="train")
        self.set_weather(self.weather)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            except p.error:
                pass
            self._client = None

    def __del__(self) -> None:  # a forgotten scene still releases its pybullet client
        try:
            self.close()
        except Exception:
            pass

    def __enter__(self) -> "TownScene":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset(self, episode_seed: int = 0) -> None:
        """Start an episode: hide every actor, darken the lamps, restart the frame counter.

        The rain streaks of frame *k* depend only on (scene seed, ``episode_seed``, *k*).
        """
        for actor_id in list(self._assigned):
            self._release(actor_id)
        for i in range(len(self._lamp_bodies)):
            self._lamp_state[i] = None
            self._show_lamp(i, None)
        self._tls_last.clear()
        self._frame = 0
        self._episode = int(episode_seed)

    @property
    def client_id(self) -> int:
        if self._client is None:
            raise SimulatorError("the scene is closed")
        return self._client

    # ------------------------------------------------------------------ construction
    def _load_tiles(self, static: StaticScene) -> None:
        """One body per tile mesh, layer by layer; the building layer :data:`ORDERS` times.

        TinyRenderer draws bodies in creation order and shades a pixel only if it passes the depth
        test, so buildings drawn far-to-near are shaded several times over. Each copy of the
        building layer is created near-to-far for one of :data:`ORDERS` headings; :meth:`update`
        shows the copy closest to the camera's heading (hidden bodies cost nothing).
        """
        c = self.client_id
        self._tile_bodies: list[int] = []
        self._tile_layer: list[str] = []
        self._tile_order: list[int] = []  # heading copy of a building tile, -1 for other layers
        bounds = []
        plan: list[tuple[meshes.TileMesh, int]] = []
        for layer in meshes.LAYERS:
            tiles = [t for t in static.tiles if t.layer == layer]
            if layer != "building":
                plan += [(t, -1) for t in sorted(tiles, key=lambda t: t.key)]
                continue
            for k in range(self._orders):
                d = (math.cos(2 * math.pi * k / self._orders), math.sin(2 * math.pi * k / self._orders))
                plan += [(t, k) for t in sorted(tiles, key=lambda t: ((t.bounds[0] + t.bounds[3]) * d[0]
                                                                     + (t.bounds[1] + t.bounds[4]) * d[1], t.key))]
        shapes: dict[str, int] = {}
        for tile, order in plan:
            vs = shapes.get(tile.file)
            if vs is None:
                vs = p.createVisualShape(p.GEOM_MESH, fileName=str(static.folder / tile.file),
                                         rgbaColor=[1, 1, 1, 0], physicsClientId=c)
                if vs < 0:
                    raise SimulatorError(f"pybullet could not load {static.folder / tile.file}")
                shapes[tile.file] = vs
            body = p.createMultiBody(0, -1, vs, physicsClientId=c)  # textured by the .obj's material
            self._tile_bodies.append(body)
            self._tile_layer.append(tile.layer)
            self._tile_order.append(order)
            self._cls[body] = ROAD if tile.layer == "road" else OTHER
            bounds.append(tile.bounds)
        b = np.asarray(bounds, np.float64).reshape(-1, 6)
        # visibility is decided per distinct box, then spread to the bodies that share it
        boxes, self._tile_box = np.unique(b[:, [0, 1, 3, 4]], axis=0, return_inverse=True)
        self._tile_box = self._tile_box.ravel()
        self._box_corners = np.stack([boxes[:, [0, 1]], boxes[:, [2, 1]], boxes[:, [2, 3]], boxes[:, [0, 3]]],
                                     axis=1)  # (B, 4, 2)
        self._box_lo, self._box_hi = boxes[:, :2], boxes[:, 2:]
        self._tile_order_arr = np.asarray(self._tile_order, np.int64)
        self._tile_visible = np.zeros(len(self._tile_bodies), bool)
        self._tile_gain = {layer: 1.0 for layer in meshes.LAYERS}

    def _create_lamps(self, folder: Path) -> None:
        """One lit-lamp body per signal head: a one-sided square (seen only from the approach)."""
        c = self.client_id
        path = folder / "lamp.obj"
        if not path.is_file():
            h = meshes.LAMP_SIZE / 2.0
            atomic_write_text(path, f"v 0 {-h} {-h}\nv 0 {h} {-h}\nv 0 {h} {h}\nv 0 {-h} {h}\nvn 1 0 0\n"
                                    "f 1//1 2//1 3//1\nf 1//1 3//1 4//1\n")
        vs = p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=[1, 1, 1, 0], physicsClientId=c)
        if vs < 0:
            raise SimulatorError(f"pybullet could not load {path}")
        for head in self.heads:
            x, y, z = head.lamps["red"]
            body = p.createMultiBody(0, -1, vs, basePosition=[x, y, -50.0], baseOrientation=_quat(head.facing),
                                     physicsClientId=c)
            self._lamp_bodies.append(body)
            self._lamp_state.append(None)
            self._lamp_shown.append(None)
            self._cls[body] = LAMP
        self._lamp_xy = np.asarray([h.position for h in self.heads], np.float64).reshape(-1, 2)
        self._heads_of: dict[str, list[int]] = {}
        for i, h in enumerate(self.heads):
            self._heads_of.setdefault(h.tls_id, []).append(i)
        self._tls_last: dict[str, str] = {}
        self._lamp_dir = np.asarray([(math.cos(h.facing), math.sin(h.facing)) for h in self.heads]).reshape(-1, 2)

    def _rebuild_luts(self) -> None:
        n = max([*self._cls.keys(), 0]) + 2
        self._cls_lut = np.full(n, OTHER, np.uint8)
        self._cls_lut[0] = SKY
        for uid, cls in self._cls.items():
            self._cls_lut[uid + 1] = cls
        old = getattr(self, "_emit_lut", np.zeros((0, 3), np.float32))
        self._emit_lut = np.zeros((n, 3), np.float32)  # lamp colour per body uid + 1
        self._emit_lut[:len(old)] = old[:n]

    def _precompute_camera(self) -> None:
        cam = self.camera
        rays = pixel_rays(cam)
        el = np.degrees(np.arcsin(np.clip(rays[..., 2], -1, 1)))
        az = np.degrees(np.arctan2(rays[..., 1], rays[..., 0]))
        self._el_base = (np.clip(np.round((el - _PANO_EL0) / _PANO_RES), 0, _PANO_H - 1) * _PANO_W).astype(np.intp)
        self._az_idx = np.round(az / _PANO_RES).astype(np.intp)
        # wet-road reflection: the sky row whose (centre-column) elevation mirrors each row's
        centre = el[:, cam.width // 2]
        self._mirror_rows = np.abs(centre[None, :] + centre[:, None]).argmin(axis=1)
        pitch = math.radians(cam.pitch_deg)
        axis = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
        self._inv_cos = (1.0 / np.clip(rays @ axis, 1e-3, None)).astype(np.float32)  # depth → distance
        self._elev = el.astype(np.float32)
        height = cam.up_m - meshes.Z_GROUND
        self._ground_dist = (height / np.maximum(np.sin(np.radians(-el)), 1e-4)).astype(np.float32)  # [m] along the ray

    # ------------------------------------------------------------------ weather
    def set_weather(self, spec: WeatherSpec) -> None:
        """Apply a weather preset: lighting, materials, sky panorama, fog, wetness and rain."""
        self.weather = spec
        c = self.client_id
        self._light = dict(
            lightDirection=list(spec.light_direction),
            lightColor=[min(1.0, v) for v in spec.light_color],
            lightAmbientCoeff=spec.ambient, lightDiffuseCoeff=spec.diffuse, lightSpecularCoeff=spec.specular,
            lightDistance=100.0, shadow=0)
        self._tile_gain = {"road": 1.0 - 0.45 * spec.wetness, "walk": 1.0 - 0.2 * spec.wetness,
                           "building": 1.0 - 0.08 * spec.wetness}
        for i, body in enumerate(self._tile_bodies):
            g = self._tile_gain[self._tile_layer[i]]
            p.changeVisualShape(body, -1, rgbaColor=[g, g, g, 1.0 if self._tile_visible[i] else 0.0],
                                physicsClientId=c)
        cached = self._weather_cache.get(spec)
        if cached is None:  # the sky and rain of a weather depend on (scene seed, weather) only
            rng = np.random.default_rng([self.seed & 0xFFFFFFFF, zlib.crc32(spec.name.encode())])
            pano = np.round(self._sky_panorama(spec, rng)).astype(np.uint32).reshape(-1, 3)
            packed = pano[:, 0] | (pano[:, 1] << 8) | (pano[:, 2] << 16)  # packed RGB, for one np.take
            cached = (packed, self._rain_layers(spec, rng) if spec.rain > 0 else None)
            self._weather_cache[spec] = cached
        self._pano, self._rain = cached
        # wet road: reflect the mirrored sky, more at grazing angles (Schlick's Fresnel, n≈1.33)
        below = np.clip(-self._elev, 0.0, 90.0)
        fresnel = 0.02 + 0.98 * (1.0 - np.sin(np.radians(below))) ** 5
        self._refl = (spec.wetness * np.clip(0.12 + 0.75 * fresnel, 0, 0.85)).astype(np.float32)
        self._rain_img = np.empty((self.camera.height, self.camera.width, 3), np.float32)
        self._rain_img[:] = np.asarray(spec.rain_color, np.float32)
        self._fog_density = np.float32(spec.fog_density)
        self._fog_start = np.float32(spec.fog_start_m)
        tint = np.full(3, spec.brightness, np.float32)
        if self.renderer == "egl":  # EGL ignores getCameraImage's light colour and coefficients
            tint *= np.minimum(np.asarray(spec.light_color, np.float32), 1.0)
        self._tint = None if np.all(tint == 1.0) else (float(tint[0]), float(tint[1]), float(tint[2]), 0.0)
        # The ground is not geometry (a big quad would cost TinyRenderer a bounding-box test over
        # the whole lower image): where nothing was drawn below the horizon, the post-processing
        # paints the flat ground, lit like an up-facing face, fogged by the ray's ground distance.
        up = max(spec.light_direction[2], 0.0)
        intensity = spec.ambient + min(spec.diffuse * up, 1.0 - spec.ambient)
        ground = np.asarray(meshes.COLORS["ground"], np.float32) * intensity * (1.0 - 0.2 * spec.wetness)
        ground = ground * np.minimum(np.asarray(spec.light_color, np.float32), 1.0) * np.float32(spec.brightness)
        self._ground_img = np.empty((self.camera.height, self.camera.width, 3), np.float32)
        self._ground_img[:] = ground
        self._bg_fog = np.where(self._elev < -0.05, self._fog_factor(self._ground_dist), 1.0).astype(np.float32)

    def _sky_panorama(self, spec: WeatherSpec, rng: np.random.Generator) -> np.ndarray:
        """(_PANO_H, _PANO_W, 3) float32 sky colour by (elevation, world azimuth)."""
        el = np.radians(_PANO_EL0 + np.arange(_PANO_H) * _PANO_RES)[:, None]
        az = np.radians(np.arange(_PANO_W) * _PANO_RES)[None, :]
        t = np.clip(el / (math.pi / 2), 0.0, 1.0) ** 0.55
        zen, hor = np.asarray(spec.sky_zenith, np.float32), np.asarray(spec.sky_horizon, np.float32)
        sky = hor * (1 - t[..., None]) + zen * t[..., None]
        sky = np.broadcast_to(sky, (_PANO_H, _PANO_W, 3)).astype(np.float32).copy()
        if spec.clouds > 0:
            noise = _smooth_noise(rng, 256, (4, 9, 21))
            el_pos = np.maximum(el, math.radians(1.0))
            dist = np.minimum(1.0 / np.tan(el_pos), 12.0)  # to a cloud layer at height 1
            u = (np.cos(az) * dist / 12.0 * 0.5 + 0.5) * 255
            v = (np.sin(az) * dist / 12.0 * 0.5 + 0.5) * 255
            n = cv2.remap(noise, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR)
            lo = 1.0 - spec.clouds
            cover = np.clip((n - lo + 0.18) / 0.36, 0.0, 1.0) * np.clip(spec.clouds * 2.0, 0.0, 1.0)
            cover = cover * np.clip(el / math.radians(3.0), 0.0, 1.0)  # none below the horizon
            shade = (0.85 + 0.15 * n)[..., None]
            cloud = np.asarray(spec.cloud_color, np.float32) * shade
            sky = sky * (1 - cover[..., None]) + cloud * cover[..., None]
        if spec.sun_glow > 0:
            se, sa = math.radians(spec.sun_elevation_deg), math.radians(spec.sun_azimuth_deg)
            cosg = np.sin(el) * math.sin(se) + np.cos(el) * math.cos(se) * np.cos(az - sa)
            g = np.arccos(np.clip(cosg, -1, 1))
            glow = spec.sun_glow * (0.75 * np.exp(-(g / 0.12) ** 2) + 0.45 * np.exp(-(g / 0.55) ** 2))
            glow = np.clip(glow * np.clip((el + math.radians(8)) / math.radians(8), 0, 1), 0, 1)[..., None]
            sky = sky * (1 - glow) + np.asarray(spec.sun_glow_color, np.float32) * glow
        return np.clip(sky, 0, 255).astype(np.float32)

    def _rain_layers(self, spec: WeatherSpec, rng: np.random.Generator) -> np.ndarray:
        """(_RAIN_LAYERS, 2H, W) float32 streak opacity, drawn once per weather from the seeded RNG."""
        h, w = self.camera.height, self.camera.width
        scale = max(h, w) / 200.0
        layers = np.zeros((_RAIN_LAYERS, 2 * h, w), np.float32)
        n = int(round(spec.rain * 260 * (h * w) / (88 * 200)))
        ang = math.radians(spec.rain_angle_deg)
        for k in range(_RAIN_LAYERS):
            img = np.zeros((2 * h, w), np.float32)
            xs = rng.uniform(-10, w + 10, n)
            ys = rng.uniform(0, 2 * h, n)
            lens = rng.uniform(4, 11, n) * scale
            alpha = rng.uniform(0.12, 0.35, n) * (0.5 + 0.5 * spec.rain)
            for x, y, ln, a in zip(xs, ys, lens, alpha):
                x2, y2 = x + math.sin(ang) * ln, y + math.cos(ang) * ln
                cv2.line(img, (int(x), int(y)), (int(x2), int(y2)), float(a), 1, cv2.LINE_AA)
            img[:h] = np.maximum(img[:h], img[h:])  # wrap so the window can slide
            img[h:] = img[:h]
            layers[k] = np.clip(img, 0, 0.6)
        return layers

    # ------------------------------------------------------------------ per step
    def update(self, ego: Pose2D, actors: Sequence[ActorState], tls_states: Mapping[str, str]) -> None:
        """Move the world to this step: ego camera pose, actor bodies (culled, pooled), lamp colours.

        ``ego``: footprint centre and yaw of the ego (no ego body is drawn); ``actors``: SUMO
        vehicles and pedestrians; ``tls_states``: ``{tls_id: state string}``, one character per
        link index (heads of traffic lights missing from it keep their last colour).
        """
        t0 = time.perf_counter()
        c = self.client_id
        self._ego = ego
        self._frame += 1
        eye, fwd, _ = camera_frame(ego, self.camera)
        ex, ey = float(eye[0]), float(eye[1])
        cy, sy = math.cos(ego.yaw), math.sin(ego.yaw)

        # actors in view
        wanted: dict[str, ActorState] = {}
        if actors:
            arr = np.array([(a.x, a.y, a.length + a.width, a.kind == "pedestrian") for a in actors], np.float64)
            reach = np.where(arr[:, 3] > 0, PEDESTRIAN_CULL_M, CULL_M)
            # 0.5 (length + width) bounds half the diagonal: a cheap, conservative radius
            vis = self._in_view(arr[:, 0] - ex, arr[:, 1] - ey, 0.5 * arr[:, 2], cy, sy, reach)
            wanted = {actors[i].actor_id: actors[i] for i in np.flatnonzero(vis)}
        for actor_id in [k for k in self._assigned if k not in wanted]:
            self._release(actor_id)
        created = False
        for actor_id, a in wanted.items():
            body = self._assigned.get(actor_id)
            if body is None:
                body, new = self._acquire(a)
                created |= new
            z = 0.0
            if a.kind == "pedestrian" and not self.network.is_drivable(a.x, a.y):
                z = meshes.Z_WALK
            pose = (a.x, a.y, z, a.yaw)
            if pose != body.pose:
                q = _quat(a.yaw)
                for uid in body.uids:
                    p.resetBasePositionAndOrientation(uid, [a.x, a.y, z], q, physicsClientId=c)
                body.pose = pose

        # static tiles in view
        order = int(round(ego.yaw / (2 * math.pi / self._orders))) % self._orders
        vis_box = self._box_in_view(ex, ey, cy, sy)
        vis_t = vis_box[self._tile_box] & ((self._tile_order_arr < 0) | (self._tile_order_arr == order))
        changed = np.nonzero(vis_t != self._tile_visible)[0]
        for i in changed:
            g = self._tile_gain[self._tile_layer[i]]
            p.changeVisualShape(self._tile_bodies[i], -1, rgbaColor=[g, g, g, 1.0 if vis_t[i] else 0.0],
                                physicsClientId=c)
        self._tile_visible = vis_t

        # signal lamps
        if self.heads:
            lx, ly = self._lamp_xy[:, 0] - ex, self._lamp_xy[:, 1] - ey
            lamp_vis = self._in_view(lx, ly, np.full(len(lx), 1.0), cy, sy, np.full(len(lx), CULL_M))
            # visors: a lamp is seen only within LAMP_VISOR of the direction it faces
            d = np.maximum(np.hypot(lx, ly), 1e-6)
            lamp_vis &= -(lx * self._lamp_dir[:, 0] + ly * self._lamp_dir[:, 1]) / d > math.cos(LAMP_VISOR)
            for tls_id, state in tls_states.items():  # re-read a light's heads only when its state changed
                if self._tls_last.get(tls_id) == state:
                    continue
                self._tls_last[tls_id] = state
                for i in self._heads_of.get(tls_id, ()):
                    li = self.heads[i].link_index
                    self._lamp_state[i] = STATE_LAMP.get(state[li] if li < len(state) else "o")
            for i, head in enumerate(self.heads):
                target = self._lamp_state[i] if lamp_vis[i] else None
                if target != self._lamp_shown[i]:
                    self._show_lamp(i, target)
        if created:
            self._rebuild_luts()
        self.timings["update"] += time.perf_counter() - t0

    def _in_view(self, xs: np.ndarray, ys: np.ndarray, rad: np.ndarray, cy: float, sy: float,
                 max_d: np.ndarray) -> np.ndarray:
        """Objects (relative position, bounding radius) inside the camera's horizontal wedge and range."""
        d = np.hypot(xs, ys)
        fwd = xs * cy + ys * sy
        lat = -xs * sy + ys * cy
        ang = np.abs(np.arctan2(lat, fwd))
        margin = np.arcsin(np.clip(rad / np.maximum(d, 1e-6), 0, 1))
        return (d - rad < max_d) & ((d <= rad + 0.5) | (ang <= self._half_fov + margin))

    def _box_in_view(self, ex: float, ey: float, cy: float, sy: float) -> np.ndarray:
        """Tile boxes that may intersect the view wedge of a camera at (ex, ey) looking along (cy, sy)."""
        nx = np.clip(ex, self._box_lo[:, 0], self._box_hi[:, 0]) - ex
        ny = np.clip(ey, self._box_lo[:, 1], self._box_hi[:, 1]) - ey
        near_ok = nx * nx + ny * ny < CULL_M * CULL_M
        if self._half_fov >= math.pi / 2 - 1e-3:
            return near_ok
        rx = self._box_corners[:, :, 0] - ex
        ry = self._box_corners[:, :, 1] - ey
        out = near_ok
        yaw = math.atan2(sy, cy)
        for sign in (+1.0, -1.0):  # outside a side of the wedge if all four corners are beyond it
            a = yaw + sign * (self._half_fov + math.pi / 2)
            out &= ((rx * math.cos(a) + ry * math.sin(a)) <= 0.0).any(axis=1)
        return out

    def _acquire(self, a: ActorState) -> tuple[_Body, bool]:
        c = self.client_id
        key = (a.kind, round(a.length, 1), round(a.width, 1), round(a.height, 1))
        pool = self._free.setdefault(key, [])
        new = not pool
        body = pool.pop() if pool else self._create_actor_body(key)
        if a.kind == "pedestrian":
            parts = [[(*_pick(TROUSERS, a.actor_id, "legs"), 1.0), (*_pick(SKIN, a.actor_id, "skin"), 1.0),
                      (*_pick(SHIRTS, a.actor_id, "shirt"), 1.0)]]
        else:
            parts = [[(*(min(1.0, v / 255.0) for v in a.color), 1.0)], [TAIL, TYRE, TYRE, GLASS]]
        # Per-shape colours; pybullet's EGL renderer ignores shapeIndex (each call colours every
        # shape of the body), so the colour set last — shirt, glass — is the one EGL shows.
        for uid, colors in zip(body.uids, parts):
            for i, rgba in enumerate(colors):
                p.changeVisualShape(uid, -1, shapeIndex=i, rgbaColor=list(rgba), physicsClientId=c)
        body.pose = None
        self._assigned[a.actor_id] = body
        return body, new

    def _release(self, actor_id: str) -> None:
        c = self.client_id
        body = self._assigned.pop(actor_id)
        for uid in body.uids:
            p.changeVisualShape(uid, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
            p.resetBasePositionAndOrientation(uid, [0.0, 0.0, -100.0], [0, 0, 0, 1], physicsClientId=c)
        body.pose = None
        self._free.setdefault(body.key, []).append(body)

    def _create_actor_body(self, key: tuple) -> _Body:
        """Boxes in the body frame (x forward, origin on the ground under the footprint centre).

        A vehicle is two bodies: the paint (one box) and the trim (rear lights, wheels, glass
        cabin), so that the EGL renderer, which colours whole bodies, still shows dark windows.
        """
        c = self.client_id
        kind, length, width, height = key
        if kind == "pedestrian":
            legs, torso, head = 0.48 * height, 0.36 * height, 0.14 * height
            parts = [([[length * 0.3, width * 0.3, legs / 2], [head / 2 * 0.9, head / 2 * 0.9, head / 2],
                       [length * 0.45, width * 0.5, torso / 2]],
                      [[0, 0, legs / 2], [0, 0, legs + torso + head / 2 + 0.01], [0, 0, legs + torso / 2]])]
        else:
            van = height >= 1.8
            bottom = 0.28
            body_top = bottom + (0.5 if van else 0.58) * (height - bottom)
            cab_len = length * (0.78 if van else 0.52)
            cab_x = -length * (0.06 if van else 0.08)
            wheel = 0.62
            parts = [([[length / 2, width / 2, (body_top - bottom) / 2]], [[0, 0, (bottom + body_top) / 2]]),
                     ([[0.03, width * 0.44, 0.07], [wheel / 2, width / 2 + 0.02, wheel / 2],
                       [wheel / 2, width / 2 + 0.02, wheel / 2], [cab_len / 2, width * 0.46, (height - body_top) / 2]],
                      [[-length / 2 - 0.01, 0, body_top - 0.16], [length * 0.32, 0, wheel / 2],
                       [-length * 0.32, 0, wheel / 2], [cab_x, 0, (body_top + height) / 2]])]
        uids = []
        for halves, frames in parts:
            vs = p.createVisualShapeArray([p.GEOM_BOX] * len(halves), halfExtents=halves, visualFramePositions=frames,
                                          physicsClientId=c)
            uid = p.createMultiBody(0, -1, vs, basePosition=[0, 0, -100.0], physicsClientId=c)
            if vs < 0 or uid < 0:
                raise SimulatorError("pybullet could not create an actor body")
            self._cls[uid] = OTHER
            uids.append(uid)
        return _Body(uids, key)

    def _show_lamp(self, i: int, lamp: str | None) -> None:
        """Light lamp ``lamp`` ('red', 'yellow', 'green') of head ``i``, or darken it (None)."""
        if lamp == self._lamp_shown[i]:
            return
        c = self.client_id
        uid = self._lamp_bodies[i]
        if lamp is not None:
            x, y, z = self.heads[i].lamps[lamp]
            rgb = LAMP_RGB[lamp]
            p.resetBasePositionAndOrientation(uid, [x, y, z], _quat(self.heads[i].facing), physicsClientId=c)
            p.changeVisualShape(uid, -1, rgbaColor=[v / 255.0 for v in rgb] + [1.0], physicsClientId=c)
            self._emit_lut[uid + 1] = rgb
        else:
            p.changeVisualShape(uid, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
        self._lamp_shown[i] = lamp

    def lamp_states(self) -> dict[tuple[str, int, str], str | None]:
        """What each head shows now: ``{(tls_id, link_index, side): 'red'|'yellow'|'green'|None}``."""
        return {(h.tls_id, h.link_index, h.side): s for h, s in zip(self.heads, self._lamp_state)}

    # ------------------------------------------------------------------ rendering
    def camera_matrices(self) -> tuple[list[float], list[float]]:
        """The current view and projection matrices as pybullet's column-major 16-float lists."""
        return gl_list(view_matrix(self._ego, self.camera)), self._proj

    def _raw(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        view, proj = self.camera_matrices()
        cam = self.camera
        _, _, rgba, depth, seg = p.getCameraImage(cam.width, cam.height, view, proj, renderer=self._pb_renderer,
                                                  physicsClientId=self.client_id, **self._light)
        shape = (cam.height, cam.width)
        return (np.asarray(rgba, np.uint8).reshape(*shape, 4), np.asarray(depth, np.float32).reshape(shape),
                np.asarray(seg, np.int32).reshape(shape))

    def render(self) -> np.ndarray:
        """The camera image of the current step: (H, W, 3) uint8 RGB."""
        t0 = time.perf_counter()
        rgba, depth, seg = self._raw()
        t1 = time.perf_counter()
        out = self._post(rgba, depth, seg)
        t2 = time.perf_counter()
        self.timings["pybullet"] += t1 - t0
        self.timings["post"] += t2 - t1
        self.timings["frames"] += 1
        return out

    def _fog_factor(self, dist: np.ndarray) -> np.ndarray:
        """Fog opacity (float32, same shape) at distances ``dist`` [m], including the far fade."""
        dist = np.asarray(dist, np.float32)
        t = dist - self._fog_start
        np.maximum(t, 0, out=t)
        t *= -self._fog_density
        np.exp(t, out=t)
        fog = np.float32(1.0) - t
        fade = dist - np.float32(FADE_FROM * CULL_M)
        fade *= np.float32(1.0 / ((1 - FADE_FROM) * CULL_M))
        np.clip(fade, 0, 1, out=fade)
        return np.maximum(fog, fade, out=fog)

    def _post(self, rgba: np.ndarray, depth: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """Sky, ground, wet road, lamp glow, fog and rain on the raw buffers → (H, W, 3) uint8.

        Vectorised with OpenCV on (H, W, 3) float32 images (numpy broadcasting over a 3-long last
        axis is several times slower); deterministic: no randomness but the pre-drawn rain layers.
        """
        cam = self.camera
        h, w = cam.height, cam.width
        rgb = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB).astype(np.float32)
        if self._tint is not None:  # exposure; under EGL also the light colour it does not apply
            rgb = cv2.multiply(rgb, self._tint)
        cls = np.take(self._cls_lut, seg + 1, mode="clip")
        bg = cls == SKY
        cv2.copyTo(self._ground_img, bg.view(np.uint8), rgb)
        yaw_idx = int(round(math.degrees(self._ego.yaw) / _PANO_RES))
        packed = np.take(self._pano, self._el_base + (self._az_idx + yaw_idx) % _PANO_W)
        sky = cv2.cvtColor(packed.view(np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB).astype(np.float32)
        if self.weather.wetness > 0:  # wet road: blend in the mirrored sky, stronger at grazing angles
            wgt = self._refl * (cls == ROAD)
            rgb = cv2.blendLinear(rgb, sky[self._mirror_rows], 1.0 - wgt, wgt)
        lamps = cls == LAMP
        if lamps.any():  # lit lamps glow in their own colour, whatever the light
            px = np.flatnonzero(lamps)
            rgb.reshape(-1, 3)[px] = self._emit_lut[seg.ravel()[px] + 1]
        # fog by distance (and the fade that hides culling); the ground's fog where nothing was drawn
        n, f = np.float32(cam.near_m), np.float32(cam.far_m)
        dist = (f * n) / (f - (f - n) * depth)
        dist *= self._inv_cos
        fog = self._fog_factor(dist)
        np.copyto(fog, self._bg_fog, where=bg)
        rgb = cv2.blendLinear(rgb, sky, 1.0 - fog, fog)
        if self._rain is not None:
            k = (self._frame + self._episode * 7919 + self.seed * 104729) % _RAIN_LAYERS
            off = (self._frame * 13 + self._episode * 31) % h
            a = self._rain[k, off:off + h]
            rgb = cv2.blendLinear(rgb, self._rain_img, 1.0 - a, a)
        return cv2.convertScaleAbs(rgb)  # rounds and saturates to uint8

def measure_raw_render_fps(scene: TownScene, n: int = 200) -> float:
    """Frames per second of pybullet's ``getCameraImage`` alone on the scene's current state."""
    scene._raw()  # warm up
    t0 = time.perf_counter()
    for _ in range(n):
        scene._raw()
    return n / (time.perf_counter() - t0)


def benchmark_town_view(network: TownNetwork, n: int = 200, n_vehicles: int = 20, n_pedestrians: int = 50,
                        weather: WeatherSpec | None = None, cache_dir: Path | None = None,
                        camera: CameraConfig | None = None, seed: int = 0, rounds: int = 1) -> dict[str, object]:
    """Time ``update()`` + ``render()`` on a drive through the town, with moving traffic.

    The ego drives 0.8 m per step (8 m/s at 10 Hz) along the vehicle lanes, switching lane every
    25 steps; ``n_vehicles`` cars and ``n_pedestrians`` pedestrians move along lanes and
    sidewalks around it; all lights change every 50 steps. The drive is repeated ``rounds``
    times and the fastest round is reported (on a shared machine the minimum is the figure
    least disturbed by other processes). Returns per-step milliseconds (``update_ms``,
    ``pybullet_ms``, ``post_ms``; ``step_ms`` wall clock and ``step_cpu_ms`` CPU time of this
    process), ``steps_per_s``, and ``raw_render_fps``: ``getCameraImage`` alone, looping on
    each of the drive's views (best round too), and ``renderer``.
    """
    rng = np.random.default_rng(seed)
    lanes = sorted((l for l in network.lanes if l.vehicles and not l.internal), key=lambda l: l.lane_id)
    walks = sorted((l for l in network.lanes if l.pedestrians_only and not l.edge_id.startswith(":")),
                   key=lambda l: l.lane_id)

    def along(lane, s: float) -> tuple[float, float, float]:
        a, b = lane.shape[0], lane.shape[-1]
        length = max(float(np.hypot(*(b - a))), 1e-6)
        q = a + (b - a) * ((s % length) / length)
        return float(q[0]), float(q[1]), math.atan2(b[1] - a[1], b[0] - a[0])

    movers = [(lanes[int(rng.integers(len(lanes)))], float(rng.uniform(0, 100)), 0.8, "vehicle")
              for _ in range(n_vehicles)]
    movers += [(walks[int(rng.integers(len(walks)))], float(rng.uniform(0, 100)), 0.12, "pedestrian")
               for _ in range(n_pedestrians if walks else 0)]
    ego_lanes = [lanes[int(i)] for i in rng.permutation(len(lanes))]
    tls = sorted(network.traffic_light_ids())
    steps = []
    for k in range(n):
        lane = ego_lanes[(k // 25) % len(ego_lanes)]
        ex, ey, eyaw = along(lane, 10.0 + 0.8 * (k % 25))
        actors = []
        for i, (ml, s0, v, kind) in enumerate(movers):
            x, y, yaw = along(ml, s0 + v * k)
            size = (4.5, 1.8, 1.5) if kind == "vehicle" else (0.5, 0.6, 1.75)
            actors.append(ActorState(f"{kind[0]}{i}", kind, x, y, yaw, v * 10, *size, (200, 40, 40)))
        phase = "G" if (k // 50) % 2 else "r"
        steps.append((Pose2D(ex, ey, eyaw), actors, {t: phase * 24 for t in tls}))
    best: dict[str, object] = {}
    with TownScene(network, camera, seed=seed, cache_dir=cache_dir, weather=weather) as scene:
        scene.update(*steps[0])
        scene.render()
        for _ in range(max(1, rounds)):
            scene.reset()
            for key in scene.timings:
                scene.timings[key] = 0.0
            t0, c0 = time.perf_counter(), time.process_time()
            for ego, actors, lights in steps:
                scene.update(ego, actors, lights)
                scene.render()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            raw_t = 0.0
            for ego, actors, lights in steps[:: max(1, n // 25)]:  # raw renders of the same views
                scene.update(ego, actors, lights)
                scene._raw()
                t1 = time.perf_counter()
                for _ in range(4):
                    scene._raw()
                raw_t += (time.perf_counter() - t1) / 4
            raw = len(steps[:: max(1, n // 25)]) / raw_t
            tm = scene.timings
            result = {"step_ms": 1000 * wall / n, "step_cpu_ms": 1000 * cpu / n, "steps_per_s": n / wall,
                      "update_ms": 1000 * tm["update"] / n, "pybullet_ms": 1000 * tm["pybullet"] / n,
                      "post_ms": 1000 * tm["post"] / n, "raw_render_fps": raw, "renderer": scene.renderer_name}
            best_raw = max(raw, float(best.get("raw_render_fps", 0.0)))  # type: ignore[arg-type]
            if not best or result["step_ms"] < best["step_ms"]:  # type: ignore[operator]
                best = result
            best["raw_render_fps"] = best_raw
    return best
