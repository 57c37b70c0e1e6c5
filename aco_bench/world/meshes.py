"""Static town geometry built from a SUMO network, as textured triangles grouped in square tiles.

What is built (all from :class:`~aco_bench.world.network.TownNetwork`, deterministic given the seed):

- streets: one strip per street (both directions together) whose texture carries the lane
  markings — dashed centre line, dashed lane separators, solid edge lines; the junction outlines;
  stop lines at signalised approaches and zebra crossings as small extra quads;
- sidewalks raised by :data:`Z_WALK` with kerb faces where they meet the road (the kerb-stone
  band is in their texture), walking areas at the corners;
- buildings along every street (boxes of varied size and colour, window bands in the texture of
  the street façade) placed on an occupancy raster so they never cover roads or sidewalks; a
  few trees and street lamps; traffic-light poles and housings (the lit lamps are dynamic bodies,
  see :class:`SignalHead`). The ground is not geometry (the scene paints it where nothing is drawn).

Why it is shaped like this (measured, see docs/CAMERA_PERF.md): pybullet's TinyRenderer
pays ~0.15 µs per triangle even off screen, ~0.04 µs per pixel of each triangle's screen bounding
box and ~0.11 µs per shaded pixel. Thin lines and kerb bands as geometry have screen bounding
boxes as large as the road they lie on, so detail goes into one texture atlas (:class:`Atlas`)
instead, and flat surfaces are cut into few, compact triangles. Triangles are wound
counter-clockwise seen from their visible side: TinyRenderer culls back faces.
"""

from __future__ import annotations

import io
import math
import zlib
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import cv2
import numpy as np

from aco_bench.errors import ConfigError
from aco_bench.world.network import LaneGeom, TownNetwork

#: Version of the geometry recipe below; part of the scene cache key — bump it on any change.
SCENE_RECIPE = 4

Z_GROUND = -0.05  # [m] the ground plane (painted by the scene's post-processing)
Z_ROAD = 0.0  # [m] asphalt
Z_MARK = 0.02  # [m] paint quads (stop lines, zebra stripes) on the asphalt
Z_WALK = 0.15  # [m] top of sidewalks and walking areas (kerb height)
ROAD_PIECE = 4.0  # [m] street strip pieces; must divide DASH_PERIOD (texture v runs over one period)
WALK_PIECE = 4.0  # [m] sidewalk pieces
POLY_EDGE = 6.0  # [m] longest triangle edge of junction and walking-area surfaces
DASH_PERIOD = 8.0  # [m] dash + gap of dashed lines
DASH_LENGTH = 3.0  # [m]
LINE_WIDTH = 0.15  # [m] edge lines and separators
CENTRE_WIDTH = 0.2  # [m] centre line
EDGE_INSET = 0.3  # [m] from the kerb to the edge line's centre
KERB_BAND = 0.22  # [m] light kerb-stone band along a sidewalk's road edge
FLOOR = 3.2  # [m] storey height of the buildings
TILE_SIZE = 50.0  # [m] side of a culling tile
MTL_FILE = "atlas.mtl"  # material of every tile mesh (texture: the atlas PNG beside it)
RASTER = 0.25  # [m] cell of the occupancy rasters used for placement

#: Mesh layers, one mesh per tile each, created (hence drawn) in this order: what usually covers
#: others first, so that pixels behind fail TinyRenderer's depth test before being shaded.
LAYERS = ("road", "walk", "building")

# Draw priority inside a tile mesh (same reason).
PRIO_MARK, PRIO_ROAD, PRIO_PROP, PRIO_BUILDING, PRIO_WALK = range(5)

COLORS: dict[str, tuple[int, int, int]] = {
    "asphalt": (72, 72, 76),
    "paint": (225, 225, 215),
    "sidewalk": (160, 156, 150),
    "kerb": (196, 194, 188),
    "ground": (96, 112, 74),
    "pole": (70, 72, 76),
    "housing": (28, 30, 32),
    "unlit_red": (70, 22, 20),
    "unlit_yellow": (70, 58, 18),
    "unlit_green": (16, 56, 30),
    "trunk": (92, 66, 44),
    "street_lamp": (235, 232, 210),
}
FACADE_COLORS = [
    (176, 160, 140), (190, 176, 150), (150, 120, 100), (170, 110, 90), (200, 190, 170),
    (140, 140, 145), (120, 110, 100), (185, 150, 115), (210, 200, 180), (160, 100, 80),
    (130, 135, 125), (195, 170, 140), (110, 100, 95), (175, 175, 165), (155, 135, 120),
    (200, 160, 130),
]
WINDOW_COLORS = [(52, 62, 78), (70, 86, 104), (40, 46, 54), (88, 104, 120)]
FOLIAGE_COLORS = [(58, 92, 48), (72, 104, 52), (50, 80, 44), (84, 110, 60)]


# --------------------------------------------------------------------------- texture atlas
class Atlas:
    """All colours and patterns of the static meshes in one texture.

    Regions are RGB images; geometry refers to a region by id and gives texture coordinates in
    the region's texels (x right, y down from its top-left). :meth:`pack` places the regions in
    shelves and converts to OpenGL texture coordinates (v = 1 at the top row of the PNG: both
    pybullet renderers were checked to sample that way). Flat colours are 4×4-texel regions
    sampled at their centre, so nearest (TinyRenderer) and bilinear (EGL) sampling agree.
    """

    WIDTH = 1024  # [texels]

    def __init__(self) -> None:
        self.images: list[np.ndarray] = []
        self._keys: dict[object, int] = {}

    def region(self, key: object, make) -> int:
        """Id of the region ``key``; ``make()`` builds its (h, w, 3) uint8 image the first time."""
        if key not in self._keys:
            img = np.ascontiguousarray(make(), dtype=np.uint8)
            if img.ndim != 3 or img.shape[2] != 3 or img.shape[1] > self.WIDTH:
                raise ValueError(f"bad atlas region {key!r}: shape {img.shape}")
            self._keys[key] = len(self.images)
            self.images.append(img)
        return self._keys[key]

    def flat(self, rgb: Sequence[int]) -> int:
        key = ("flat", int(rgb[0]), int(rgb[1]), int(rgb[2]))
        return self.region(key, lambda: np.broadcast_to(np.asarray(key[1:], np.uint8), (4, 4, 3)))

    def named(self, name: str) -> int:
        return self.flat(COLORS[name])

    def size(self, region: int) -> tuple[int, int]:
        """(height, width) of a region in texels."""
        h, w = self.images[region].shape[:2]
        return h, w

    def pack(self) -> tuple[np.ndarray, np.ndarray]:
        """The texture (H, W, 3) uint8 and each region's top-left texel (R, 2) as (x, y)."""
        order = sorted(range(len(self.images)), key=lambda i: (-self.images[i].shape[0], i))
        offsets = np.zeros((len(self.images), 2), np.int64)
        x = y = shelf = 0
        for i in order:
            h, w = self.images[i].shape[:2]
            if x + w > self.WIDTH:
                x, y, shelf = 0, y + shelf, 0
            offsets[i] = (x, y)
            x += w
            shelf = max(shelf, h)
        height = max(4, int(2 ** math.ceil(math.log2(max(y + shelf, 1)))))
        tex = np.zeros((height, self.WIDTH, 3), np.uint8)
        for i, (ox, oy) in enumerate(offsets):
            h, w = self.images[i].shape[:2]
            tex[oy:oy + h, ox:ox + w] = self.images[i]
        return tex, offsets


# --------------------------------------------------------------------------- polylines
def clean_polyline(shape: np.ndarray, what: str) -> np.ndarray:
    """(N, 2) float64 with consecutive duplicates removed; ConfigError naming ``what`` if unusable."""
    pts = np.asarray(shape, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] < 2:
        raise ConfigError(f"{what}: shape needs at least two points (got {pts.shape}); cannot triangulate it")
    pts = pts[:, :2]
    if not np.all(np.isfinite(pts)):
        raise ConfigError(f"{what}: shape has non-finite coordinates; cannot triangulate it")
    keep = [0]
    for i in range(1, len(pts)):
        if np.hypot(*(pts[i] - pts[keep[-1]])) > 1e-3:
            keep.append(i)
    if len(keep) < 2:
        raise ConfigError(f"{what}: shape has fewer than two distinct points {pts.tolist()}; cannot triangulate it")
    return pts[keep]


def polyline_length(pts: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def vertex_normals(pts: np.ndarray) -> np.ndarray:
    """(N, 2) left normals at the vertices, mitred (scaled so offset edges stay parallel)."""
    seg = np.diff(pts, axis=0)
    seg /= np.hypot(*seg.T)[:, None]
    n = np.c_[-seg[:, 1], seg[:, 0]]
    out = np.empty_like(pts)
    out[0], out[-1] = n[0], n[-1]
    if len(n) > 1:
        mid = n[:-1] + n[1:]
        norm = np.hypot(*mid.T)
        mid = np.where(norm[:, None] > 1e-6, mid / np.maximum(norm, 1e-9)[:, None], n[:-1])
        cos_half = np.sum(mid * n[1:], axis=1)
        out[1:-1] = mid / np.clip(cos_half, 0.35, None)[:, None]
    return out


def offset_polyline(pts: np.ndarray, d: float) -> np.ndarray:
    """The polyline moved ``d`` metres to its left (negative: right)."""
    return pts + vertex_normals(pts) * d


def sub_polyline(pts: np.ndarray, s0: float, s1: float) -> np.ndarray | None:
    """The part of a polyline between arc lengths ``s0`` < ``s1`` [m], or None if empty."""
    cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
    s0, s1 = max(s0, 0.0), min(s1, cum[-1])
    if s1 - s0 < 1e-3:
        return None

    def at(s: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(cum, s) - 1, 0, len(pts) - 2))
        t = (s - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
        return pts[i] + (pts[i + 1] - pts[i]) * t

    inner = pts[(cum > s0) & (cum < s1)]
    return np.vstack([at(s0), inner, at(s1)])


def point_at(pts: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and unit direction at arc length ``s`` [m]."""
    seg = sub_polyline(pts, max(s - 0.05, 0.0), s + 0.05)
    if seg is None:
        seg = pts[-2:]
    d = seg[-1] - seg[0]
    return (seg[0] + seg[-1]) / 2.0, d / max(np.hypot(*d), 1e-9)


# --------------------------------------------------------------------------- primitives
def strip(pts: np.ndarray, d_left: float, d_right: float, z: float) -> np.ndarray:
    """(2(N-1), 3, 3) triangles of the band between offsets ``d_right`` < ``d_left``, facing up."""
    return band(offset_polyline(pts, d_left), offset_polyline(pts, d_right), z)


def band(left: np.ndarray, right: np.ndarray, z: float) -> np.ndarray:
    """Up-facing triangles between two polylines of equal length (``left`` on the left)."""
    lz = np.c_[left, np.full(len(left), z)]
    rz = np.c_[right, np.full(len(right), z)]
    t1 = np.stack([rz[:-1], rz[1:], lz[1:]], axis=1)
    t2 = np.stack([rz[:-1], lz[1:], lz[:-1]], axis=1)
    return np.concatenate([t1, t2])


def wall(pts: np.ndarray, z0: float, z1: float) -> np.ndarray:
    """Vertical band along a polyline from ``z0`` to ``z1``, visible from the polyline's right side."""
    b = np.c_[pts, np.full(len(pts), z0)]
    t = np.c_[pts, np.full(len(pts), z1)]
    t1 = np.stack([b[:-1], b[1:], t[1:]], axis=1)
    t2 = np.stack([b[:-1], t[1:], t[:-1]], axis=1)
    return np.concatenate([t1, t2])


def quad(a: Sequence[float], b: Sequence[float], c: Sequence[float], d: Sequence[float]) -> np.ndarray:
    """Two triangles of the quad a-b-c-d (counter-clockwise seen from the visible side)."""
    a, b, c, d = (np.asarray(v, np.float64) for v in (a, b, c, d))
    return np.stack([np.stack([a, b, c]), np.stack([a, c, d])])


def signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def box_walls(footprint: np.ndarray, z0: float, z1: float) -> list[np.ndarray]:
    """The outward-facing side walls of a prism over a counter-clockwise footprint, one per side."""
    ring = np.vstack([footprint, footprint[:1]])
    # for a CCW polygon the outside is on the right of each side
    return [wall(ring[i:i + 2], z0, z1) for i in range(len(footprint))]


def roof(footprint: np.ndarray, z: float) -> np.ndarray:
    """Up-facing fan over a convex counter-clockwise footprint."""
    p = np.c_[footprint, np.full(len(footprint), z)]
    return np.stack([np.stack([p[0], p[i], p[i + 1]]) for i in range(1, len(p) - 1)])


def oriented_box(center: Sequence[float], yaw: float, size: Sequence[float]) -> np.ndarray:
    """Closed box (12 triangles): centre (x, y, z) [m], yaw [rad], size (along yaw, across, height)."""
    cx, cy, cz = center
    lx, wy, hz = size[0] / 2.0, size[1] / 2.0, size[2] / 2.0
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[lx, wy], [-lx, wy], [-lx, -wy], [lx, -wy]])  # CCW
    fp = np.c_[cx + local[:, 0] * c - local[:, 1] * s, cy + local[:, 0] * s + local[:, 1] * c]
    z0, z1 = cz - hz, cz + hz
    bottom = roof(fp[::-1], z0)  # reversed: faces down
    return np.concatenate([*box_walls(fp, z0, z1), roof(fp, z1), bottom])


def triangulate_polygon(poly: np.ndarray, what: str) -> np.ndarray:
    """(M, 3) vertex indices triangulating a simple polygon, counter-clockwise.

    Hand-written ear clipping: none of the project's dependencies triangulates polygons
    (scipy's Delaunay ignores the outline, so concave junction shapes would get triangles
    outside them), and SUMO's junction and walking-area outlines have at most a few dozen points.
    Returns indices into the *cleaned* polygon returned alongside by :func:`clean_polygon`.
    """
    n = len(poly)
    idx = list(range(n))
    tris: list[tuple[int, int, int]] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 4 * n * n:
            raise ConfigError(f"{what}: outline is not a simple polygon; cannot triangulate it")
        found = False
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = poly[i0], poly[i1], poly[i2]
            if cross(a, b, c) <= 1e-9:  # reflex or flat corner: not an ear
                continue
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = poly[j]
                if cross(a, b, p) >= -1e-9 and cross(b, c, p) >= -1e-9 and cross(c, a, p) >= -1e-9:
                    inside = True
                    break
            if inside:
                continue
            tris.append((i0, i1, i2))
            del idx[k]
            found = True
            break
        if not found:
            raise ConfigError(f"{what}: outline is not a simple polygon; cannot triangulate it")
    tris.append((idx[0], idx[1], idx[2]))
    return np.asarray(tris, dtype=np.int64)


def clean_polygon(shape: Iterable[Sequence[float]], what: str) -> np.ndarray:
    """(N, 2) counter-clockwise outline without repeated or collinear points; ConfigError if degenerate."""
    pts = clean_polyline(np.asarray(list(shape), dtype=np.float64), what)
    if len(pts) > 2 and np.hypot(*(pts[0] - pts[-1])) < 1e-3:
        pts = pts[:-1]
    changed = True
    while changed and len(pts) >= 3:  # drop collinear points
        changed = False
        for i in range(len(pts)):
            a, b, c = pts[i - 1], pts[i], pts[(i + 1) % len(pts)]
            cr = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
            if abs(cr) < 1e-6:
                pts = np.delete(pts, i, axis=0)
                changed = True
                break
    if len(pts) < 3 or abs(signed_area(pts)) < 1e-4:
        raise ConfigError(f"{what}: outline encloses no area; cannot triangulate it")
    return pts if signed_area(pts) > 0 else pts[::-1]


def subdivide(tris: np.ndarray, max_edge: float) -> np.ndarray:
    """Split triangles (M, 3, 3) at the midpoint of their longest edge until no edge exceeds ``max_edge`` [m].

    Keeps the winding. Ear clipping yields slivers across whole junctions, whose screen bounding
    boxes TinyRenderer would scan pixel by pixel; small triangles scan little.
    """
    out = []
    work = np.asarray(tris, np.float64)
    for _ in range(32):
        if not len(work):
            break
        e = np.stack([np.linalg.norm(work[:, (i + 1) % 3] - work[:, i], axis=1) for i in range(3)], axis=1)
        longest = e.argmax(axis=1)
        long_ = e.max(axis=1) > max_edge
        out.append(work[~long_])
        work = work[long_]
        if not len(work):
            break
        k = longest[long_]
        a = work[np.arange(len(work)), k]
        b = work[np.arange(len(work)), (k + 1) % 3]
        c = work[np.arange(len(work)), (k + 2) % 3]
        m = (a + b) / 2.0
        work = np.concatenate([np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])
    out.append(work)
    return np.concatenate(out)


def polygon_tris(shape: Iterable[Sequence[float]], z: float, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Up-facing triangles (M, 3, 3) of a polygon at height ``z``, and its cleaned CCW outline."""
    poly = clean_polygon(shape, what)
    idx = triangulate_polygon(poly, what)
    p3 = np.c_[poly, np.full(len(poly), z)]
    return subdivide(p3[idx], POLY_EDGE), poly


# --------------------------------------------------------------------------- rasters
class Raster:
    """A boolean occupancy map of the town at :data:`RASTER` metres per cell."""

    def __init__(self, xmin: float, ymin: float, xmax: float, ymax: float, res: float = RASTER):
        self.origin = np.array([xmin, ymin])
        self.res = res
        self.shape = (int(math.ceil((ymax - ymin) / res)) + 1, int(math.ceil((xmax - xmin) / res)) + 1)
        self.img = np.zeros(self.shape, np.uint8)

    def px(self, pts: np.ndarray) -> np.ndarray:
        return np.round((np.asarray(pts)[..., :2] - self.origin) / self.res).astype(np.int32)

    def fill_poly(self, pts: np.ndarray) -> None:
        cv2.fillPoly(self.img, [self.px(pts)], 1)

    def line(self, pts: np.ndarray, width: float) -> None:
        cv2.polylines(self.img, [self.px(pts)], False, 1, thickness=max(1, int(round(width / self.res))))

    def disk(self, xy: Sequence[float], radius: float) -> None:
        c = self.px(np.asarray(xy))
        cv2.circle(self.img, (int(c[0]), int(c[1])), max(1, int(round(radius / self.res))), 1, -1)

    def occupied(self, pts: np.ndarray) -> np.ndarray:
        """Per point (N, 2): True where the map is set (outside the map counts as free)."""
        p = self.px(pts).reshape(-1, 2)
        ok = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] < self.shape[1]) & (p[:, 1] < self.shape[0])
        out = np.zeros(len(p), bool)
        out[ok] = self.img[p[ok, 1], p[ok, 0]] > 0
        return out

    def poly_free(self, poly: np.ndarray) -> bool:
        """True if no set cell lies under the polygon."""
        p = self.px(poly)
        x0, y0 = np.maximum(p.min(axis=0) - 1, 0)
        x1, y1 = np.minimum(p.max(axis=0) + 2, [self.shape[1], self.shape[0]])
        if x1 <= x0 or y1 <= y0:
            return True
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(mask, [p - [x0, y0]], 1)
        return not np.any(self.img[y0:y1, x0:x1] & mask)


# --------------------------------------------------------------------------- geometry container
@dataclass
class Geometry:
    """Triangles being collected, in chunks: atlas region, texel coordinates, layer, priority, tile anchor."""

    atlas: Atlas = field(default_factory=Atlas)
    chunks: list[tuple[np.ndarray, int, np.ndarray | None, int, int, np.ndarray | None]] = field(default_factory=list)

    def add(self, tris: np.ndarray, region: int, layer: str = "building", prio: int = PRIO_PROP,
            anchor: Sequence[float] | None = None, uv: np.ndarray | None = None) -> None:
        """Add (M, 3, 3) triangles textured with atlas ``region``.

        ``uv``: (M, 3, 2) texel coordinates inside the region (None: its centre, a flat colour);
        ``anchor`` (x, y) puts all of them in one tile (else each by its centroid).
        """
        tris = np.asarray(tris, dtype=np.float64).reshape(-1, 3, 3)
        if len(tris):
            uv_arr = None if uv is None else np.asarray(uv, np.float64).reshape(-1, 3, 2)
            anchor_arr = None if anchor is None else np.asarray(anchor, np.float64)[:2]
            self.chunks.append((tris, region, uv_arr, LAYERS.index(layer), prio, anchor_arr))

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything packed: ``tris`` (T, 3, 3), ``uv`` (T, 3, 2) OpenGL texture coordinates,
        ``layer``, ``prio`` (T,), ``anchor`` (T, 2), and the atlas ``texture`` (H, W, 3) uint8."""
        tex, offsets = self.atlas.pack()
        th, tw = tex.shape[:2]
        tris, uvs, layer, prio, anchor = [], [], [], [], []
        for t, region, uv, lay, pr, anc in self.chunks:
            h, w = self.atlas.size(region)
            if uv is None:
                uv = np.broadcast_to(np.array([w / 2.0, h / 2.0]), (len(t), 3, 2))
            uv = np.clip(uv, [0.5, 0.5], [w - 0.5, h - 0.5])  # stay inside the region
            ox, oy = offsets[region]
            uvs.append(np.stack([(ox + uv[..., 0]) / tw, 1.0 - (oy + uv[..., 1]) / th], axis=-1))
            tris.append(t)
            layer.append(np.full(len(t), lay))
            prio.append(np.full(len(t), pr))
            anchor.append(np.repeat(anc[None], len(t), axis=0) if anc is not None else t[:, :, :2].mean(axis=1))
        if not tris:
            return {"tris": np.zeros((0, 3, 3)), "uv": np.zeros((0, 3, 2)), "layer": np.zeros(0, np.int64),
                    "prio": np.zeros(0, np.int64), "anchor": np.zeros((0, 2)), "texture": tex}
        return {"tris": np.concatenate(tris), "uv": np.concatenate(uvs), "layer": np.concatenate(layer),
                "prio": np.concatenate(prio), "anchor": np.concatenate(anchor), "texture": tex}


# --------------------------------------------------------------------------- lanes
def _lane_index(lane: LaneGeom) -> int:
    try:
        return int(lane.lane_id.rsplit("_", 1)[1])
    except (IndexError, ValueError):
        return 0


def _lane_what(lane: LaneGeom) -> str:
    return f"lane '{lane.lane_id}'"


def drivable_raster(lanes: Sequence[LaneGeom], bounds: tuple[float, float, float, float],
                    junctions: Sequence[np.ndarray] = ()) -> Raster:
    """Where the asphalt is: vehicle lanes (internal ones included) and junction outlines."""
    r = Raster(*bounds)
    for lane in lanes:
        if not lane.pedestrians_only and len(lane.shape) >= 2 and np.all(np.isfinite(lane.shape)):
            r.line(lane.shape, lane.width)
    for poly in junctions:
        r.fill_poly(poly)
    return r


def _bounds_of(lanes: Sequence[LaneGeom], margin: float) -> tuple[float, float, float, float]:
    pts = np.concatenate([np.asarray(l.shape, np.float64)[:, :2] for l in lanes if len(l.shape)]) \
        if lanes else np.zeros((1, 2))
    pts = pts[np.all(np.isfinite(pts), axis=1)] if np.any(np.all(np.isfinite(pts), axis=1)) else np.zeros((1, 2))
    return (float(pts[:, 0].min() - margin), float(pts[:, 1].min() - margin),
            float(pts[:, 0].max() + margin), float(pts[:, 1].max() + margin))


def build_road_mesh(lanes: Sequence[LaneGeom], geometry: Geometry | None = None,
                    drivable: Raster | None = None, stop_lanes: Iterable[str] = (), seed: int = 0) -> Geometry:
    """Streets (asphalt with textured markings), sidewalks with kerbs, stop lines and zebra crossings.

    Opposite-direction edges whose centre borders coincide become one street strip; internal
    (junction) vehicle lanes are skipped (the junction outlines cover them). A lane whose shape
    cannot be triangulated (fewer than two distinct points, non-finite coordinates, non-positive
    width) is a ConfigError naming the lane. ``stop_lanes``: ids of vehicle lanes ending at a
    traffic light (they get a stop line). ``drivable``: the asphalt raster used to find which side
    of a sidewalk has the kerb (built from ``lanes`` if not given).
    """
    geo = geometry or Geometry()
    atlas = geo.atlas
    paint = atlas.named("paint")
    shapes: dict[str, np.ndarray] = {}
    for lane in lanes:  # validate every lane first: a broken one must fail loudly, whatever its kind
        if not (math.isfinite(lane.width) and lane.width > 0):
            raise ConfigError(f"{_lane_what(lane)}: width {lane.width} is not positive; cannot triangulate it")
        shapes[lane.lane_id] = clean_polyline(lane.shape, _lane_what(lane))
    if drivable is None:
        drivable = drivable_raster(lanes, _bounds_of(lanes, 20.0))
    stop = set(stop_lanes)

    by_edge: dict[str, list[LaneGeom]] = {}
    for lane in lanes:
        if not lane.internal and not lane.pedestrians_only:
            by_edge.setdefault(lane.edge_id, []).append(lane)
    for elanes in by_edge.values():
        elanes.sort(key=_lane_index)
    # each edge's centre border (left border of its leftmost lane), to pair opposite directions
    centre: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for edge_id, elanes in by_edge.items():
        left = elanes[-1]
        pts = shapes[left.lane_id]
        centre[edge_id] = point_at(offset_polyline(pts, left.width / 2.0), polyline_length(pts) / 2.0)
    done: set[str] = set()
    for edge_id in sorted(by_edge):
        if edge_id in done:
            continue
        mid, d = centre[edge_id]
        opposite = next((o for o in sorted(by_edge) if o != edge_id and o not in done
                         and np.hypot(*(centre[o][0] - mid)) < 0.5 and float(np.dot(d, centre[o][1])) < -0.9), None)
        done.update({edge_id} | ({opposite} if opposite else set()))
        _street(geo, by_edge[edge_id], by_edge[opposite] if opposite else [], shapes, seed)

    for lane in sorted(lanes, key=lambda l: l.lane_id):
        pts = shapes[lane.lane_id]
        if lane.pedestrians_only:
            if lane.edge_id.startswith(":"):  # inside a junction: a crossing, drawn as zebra stripes
                _zebra(geo, pts, lane.width, paint)
            else:
                _sidewalk(geo, _pieces(pts, WALK_PIECE)[0], lane.width / 2.0, drivable)
        elif lane.lane_id in stop and not lane.internal:
            total = polyline_length(pts)
            piece = sub_polyline(pts, total - 0.75, total - 0.3)
            if piece is not None:
                half = lane.width / 2.0
                geo.add(strip(piece, half - 0.05, -half + 0.05, Z_MARK), paint, "road", PRIO_MARK)
    return geo


def _pieces(pts: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The polyline with extra points at every multiple of ``step`` [m] of arc length, and the
    arc length of each point."""
    cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
    marks = np.arange(step, cum[-1] - 1e-6, step)
    s_all = np.unique(np.r_[cum, marks])
    s_all = s_all[np.r_[True, np.diff(s_all) > 1e-6]]
    x = np.interp(s_all, cum, pts[:, 0])
    y = np.interp(s_all, cum, pts[:, 1])
    return np.c_[x, y], s_all


def _street_texture(right: Sequence[float], left: Sequence[float], rng: np.random.Generator) -> np.ndarray:
    """Cross-section texture of a street: x across (from the right kerb of the forward lanes),
    y along one dash period. ``right``/``left``: lane widths [m] of the two directions, outwards."""
    widths = list(right) + list(left)
    total = float(sum(widths))
    nu = int(min(Atlas.WIDTH, max(8, round(total / 0.05))))
    nv = 32
    t = (np.arange(nu) + 0.5) / nu * total  # [m] across
    s = (np.arange(nv) + 0.5) / nv * DASH_PERIOD  # [m] along
    dash = (s < DASH_LENGTH)[:, None]
    asphalt = np.asarray(COLORS["asphalt"], np.float32)
    img = np.broadcast_to(asphalt, (nv, nu, 3)).copy()
    img *= (1.0 + 0.035 * rng.standard_normal((nv, nu, 1))).astype(np.float32)  # grain
    w_r = float(sum(right))
    for k, lane_w in enumerate(widths):  # darker wheel tracks in each lane
        c = float(sum(widths[:k])) + lane_w / 2.0
        track = (np.abs(np.abs(t - c) - 0.8) < 0.3)[None, :, None]
        img = np.where(track, img * 0.93, img)
    lines: list[tuple[float, float, bool]] = [(EDGE_INSET, LINE_WIDTH, False)]
    acc = 0.0
    for lane_w in right[:-1]:
        acc += lane_w
        lines.append((acc, LINE_WIDTH, True))
    if left:
        lines.append((w_r, CENTRE_WIDTH, True))
        acc = w_r
        for lane_w in left[:-1]:
            acc += lane_w
            lines.append((acc, LINE_WIDTH, True))
        lines.append((total - EDGE_INSET, LINE_WIDTH, False))
    else:
        lines.append((total - EDGE_INSET, LINE_WIDTH, False))
    paint = np.asarray(COLORS["paint"], np.float32)
    for centre, width, dashed in lines:
        cols = (np.abs(t - centre) <= width / 2.0)[None, :]
        mask = (cols & dash) if dashed else np.broadcast_to(cols, (nv, nu))
        img[mask] = paint
    return np.clip(img, 0, 255).astype(np.uint8)


def _street(geo: Geometry, forward: list[LaneGeom], backward: list[LaneGeom], shapes: dict[str, np.ndarray],
            seed: int) -> None:
    """One strip from the forward edge's right kerb over both directions, markings in the texture."""
    base = forward[0]
    right = [l.width for l in forward]
    left = [l.width for l in backward]
    total = float(sum(right) + sum(left))
    key = ("street", tuple(round(w, 3) for w in right), tuple(round(w, 3) for w in left))
    region = geo.atlas.region(key, lambda: _street_texture(right, left, _stable_rng(seed, repr(key))))
    h, w = geo.atlas.size(region)
    pts, s = _pieces(shapes[base.lane_id], ROAD_PIECE)
    d_right = -base.width / 2.0
    r_line, l_line = offset_polyline(pts, d_right), offset_polyline(pts, d_right + total)
    tris = band(l_line, r_line, Z_ROAD)
    n = len(pts) - 1
    # texel coordinates: x across (0 at the right kerb), y along within the dash period
    period0 = np.floor(s[:-1] / DASH_PERIOD + 1e-9) * DASH_PERIOD
    y0 = (s[:-1] - period0) / DASH_PERIOD * h
    y1 = (s[1:] - period0) / DASH_PERIOD * h
    xr, xl = np.zeros(n), np.full(n, float(w))
    # band() returns (r0, r1, l1) then (r0, l1, l0) per piece
    uv1 = np.stack([np.c_[xr, y0], np.c_[xr, y1], np.c_[xl, y1]], axis=1)
    uv2 = np.stack([np.c_[xr, y0], np.c_[xl, y1], np.c_[xl, y0]], axis=1)
    geo.add(tris, region, "road", PRIO_ROAD, uv=np.concatenate([uv1, uv2]))


def _sidewalk_texture(kerb_left: bool, kerb_right: bool, width: float) -> np.ndarray:
    nu = max(8, int(round(width / 0.05)))
    t = (np.arange(nu) + 0.5) / nu * width  # [m] from the right border
    img = np.broadcast_to(np.asarray(COLORS["sidewalk"], np.uint8), (4, nu, 3)).copy()
    kerb = np.asarray(COLORS["kerb"], np.uint8)
    if kerb_right:
        img[:, t < KERB_BAND] = kerb
    if kerb_left:
        img[:, t > width - KERB_BAND] = kerb
    return img


def _sidewalk(geo: Geometry, fine: np.ndarray, half: float, drivable: Raster) -> None:
    """A raised sidewalk strip; on each piece's side that borders asphalt, a kerb face (and the
    kerb-stone band of the texture)."""
    kerb_face = geo.atlas.named("kerb")
    nrm = vertex_normals(fine)
    mid = (fine[:-1] + fine[1:]) / 2.0
    n_mid = (nrm[:-1] + nrm[1:]) / 2.0
    road_left = drivable.occupied(mid + n_mid * (half + 0.4))
    road_right = drivable.occupied(mid - n_mid * (half + 0.4))
    outer_l, outer_r = offset_polyline(fine, half), offset_polyline(fine, -half)
    for i in range(len(fine) - 1):
        sl = slice(i, i + 2)
        kl, kr = bool(road_left[i]), bool(road_right[i])
        region = geo.atlas.region(("sidewalk", kl, kr, round(2 * half, 3)),
                                  lambda: _sidewalk_texture(kl, kr, 2 * half))
        h, w = geo.atlas.size(region)
        tris = band(outer_l[sl], outer_r[sl], Z_WALK)
        uv = np.array([[[0, h / 2], [0, h / 2], [w, h / 2]], [[0, h / 2], [w, h / 2], [w, h / 2]]], np.float64)
        geo.add(tris, region, "walk", PRIO_WALK, uv=uv)
        if kl:
            geo.add(wall(outer_l[sl][::-1], Z_ROAD, Z_WALK), kerb_face, layer="walk", prio=PRIO_WALK)  # faces the road
        if kr:
            geo.add(wall(outer_r[sl], Z_ROAD, Z_WALK), kerb_face, layer="walk", prio=PRIO_WALK)


def _zebra(geo: Geometry, pts: np.ndarray, width: float, paint: int) -> None:
    """Stripes along the traffic direction, 0.5 m wide every metre across the crossing."""
    total = polyline_length(pts)
    s = 0.6
    while s + 0.5 < total - 0.4:
        mid, d = point_at(pts, s + 0.25)
        n = np.array([-d[1], d[0]])
        a, b = mid - d * 0.25, mid + d * 0.25
        h = width * 0.42
        geo.add(quad([*(a - n * h), Z_MARK], [*(b - n * h), Z_MARK], [*(b + n * h), Z_MARK],
                     [*(a + n * h), Z_MARK]), paint, "road", PRIO_MARK)
        s += 1.0


# --------------------------------------------------------------------------- signals
@dataclass(frozen=True)
class SignalHead:
    """A traffic-light head facing one signalised approach.

    ``position``: pole base (x, y) [m]; ``facing``: yaw [rad] the lamps face (towards the approaching
    traffic); ``lamps``: lit-lamp centre (x, y, z) [m] for 'red', 'yellow', 'green'. The head shows
    the SUMO state character of ``link_index`` of ``tls_id`` (the approach's straight-on link, else
    its first link).
    """

    tls_id: str
    link_index: int
    lane_id: str
    side: str  # 'near' (before the junction) or 'far' (across it)
    position: tuple[float, float]
    facing: float
    lamps: dict[str, tuple[float, float, float]]


HEAD_Z = (2.95, 4.3)  # [m] bottom and top of a housing
HEAD_SIZE = (0.32, 0.56)  # [m] depth (along facing) and width of a housing
LAMP_SIZE = 0.38  # [m] side of a lamp square
LAMP_Z = {"red": 3.98, "yellow": 3.625, "green": 3.27}  # [m] lamp centre heights


def _right_offset(edge_lanes: list, lane) -> float:
    """Distance [m] from a lane's centre to the right border of its edge (sumolib lanes)."""
    off = lane.getWidth() / 2.0
    for other in edge_lanes:
        if other.getIndex() < lane.getIndex():
            off += other.getWidth()
    return off


def signal_heads(network: TownNetwork) -> list[SignalHead]:
    """One near-side and (where a straight-on link exists) one far-side head per signalised vehicle lane."""
    heads: list[SignalHead] = []
    for tls in sorted(network.net.getTrafficLights(), key=lambda t: t.getID()):
        links: dict[str, list[tuple[int, object, str]]] = {}
        for in_lane, out_lane, link in tls.getConnections():
            if not in_lane.allows("passenger") or in_lane.getEdge().getFunction() != "":
                continue
            direction = ""
            for conn in in_lane.getOutgoing():
                if conn.getToLane() is out_lane or conn.getToLane().getID() == out_lane.getID():
                    direction = conn.getDirection()
            links.setdefault(in_lane.getID(), []).append((int(link), out_lane, direction))
        for lane_id in sorted(links):
            lane = network.net.getLane(lane_id)
            options = sorted(links[lane_id], key=lambda t: (t[2] != "s", t[0]))
            link, out_lane, direction = options[0]
            pts = clean_polyline(np.asarray(lane.getShape()), f"lane '{lane_id}'")
            total = polyline_length(pts)
            end, d = point_at(pts, total - 0.05)
            r = np.array([d[1], -d[0]])
            off = _right_offset(lane.getEdge().getLanes(), lane) - 0.55
            heads.append(_head(tls.getID(), link, lane_id, "near", end + r * off - d * 0.6, d))
            if direction == "s":
                opts = clean_polyline(np.asarray(out_lane.getShape()), f"lane '{out_lane.getID()}'")
                start, d2 = point_at(opts, 0.05)
                r2 = np.array([d2[1], -d2[0]])
                off2 = _right_offset(out_lane.getEdge().getLanes(), out_lane) - 0.55
                heads.append(_head(tls.getID(), link, lane_id, "far", start + r2 * off2 + d2 * 0.8, d2))
    return heads


def _head(tls_id: str, link: int, lane_id: str, side: str, base: np.ndarray, approach: np.ndarray) -> SignalHead:
    f = -approach  # the lamps face the approaching traffic
    face = base + f * (HEAD_SIZE[0] / 2.0 + 0.025)
    lamps = {k: (float(face[0]), float(face[1]), z) for k, z in LAMP_Z.items()}
    return SignalHead(tls_id, link, lane_id, side, (float(base[0]), float(base[1])),
                      float(math.atan2(f[1], f[0])), lamps)


def _head_geometry(geo: Geometry, head: SignalHead) -> None:
    pal = geo.atlas
    x, y = head.position
    yaw = head.facing
    f = np.array([math.cos(yaw), math.sin(yaw)])
    anchor = (x, y)
    geo.add(_prism((x, y), yaw, (0.16, 0.16), Z_WALK - 0.1, HEAD_Z[0]), pal.named("pole"), anchor=anchor)
    geo.add(_prism((x, y), yaw, HEAD_SIZE, HEAD_Z[0], HEAD_Z[1], top=True), pal.named("housing"), anchor=anchor)
    face = np.array([x, y]) + f * (HEAD_SIZE[0] / 2.0 + 0.008)
    for color, z in LAMP_Z.items():
        geo.add(_front_quad(face, f, LAMP_SIZE / 2.0, z), pal.named(f"unlit_{color}"), anchor=anchor)


def _front_quad(center_xy: np.ndarray, f: np.ndarray, h: float, z: float) -> np.ndarray:
    """A vertical square of half-size ``h`` centred at (center_xy, z), visible from direction ``f``."""
    n = np.array([-f[1], f[0]])
    a, b = center_xy + n * h, center_xy - n * h
    return wall(np.stack([a, b]), z - h, z + h) if _faces(a, b, f) else wall(np.stack([b, a]), z - h, z + h)


def _faces(p0: np.ndarray, p1: np.ndarray, f: np.ndarray) -> bool:
    """True if ``wall(p0→p1)`` (visible from its right) is visible from direction ``f``."""
    d = p1 - p0
    right = np.array([d[1], -d[0]])
    return float(np.dot(right, f)) > 0


def _prism(center: Sequence[float], yaw: float, size: Sequence[float], z0: float, z1: float,
           top: bool = False) -> np.ndarray:
    """Side walls (and optionally the top) of an oriented box: ``size`` = (along yaw, across) [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    lx, wy = size[0] / 2.0, size[1] / 2.0
    local = np.array([[lx, wy], [-lx, wy], [-lx, -wy], [lx, -wy]])
    fp = np.c_[center[0] + local[:, 0] * c - local[:, 1] * s, center[1] + local[:, 0] * s + local[:, 1] * c]
    parts = box_walls(fp, z0, z1)
    if top:
        parts.append(roof(fp, z1))
    return np.concatenate(parts)


# --------------------------------------------------------------------------- the town
@dataclass
class StaticGeometry:
    """The built town: triangles and atlas texture (see :meth:`Geometry.arrays`) and signal heads."""

    arrays: dict[str, np.ndarray]
    heads: list[SignalHead]
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of the network [m]
    n_buildings: int


def _vehicle_edges_sorted(network: TownNetwork) -> list:
    return sorted(network.vehicle_edges(), key=lambda e: e.getID())


def _stable_rng(seed: int, *keys: str) -> np.random.Generator:
    return np.random.default_rng([seed & 0xFFFFFFFF, *[zlib.crc32(k.encode()) for k in keys]])


def build_town_geometry(network: TownNetwork, seed: int = 0) -> StaticGeometry:
    """Every static triangle of the town, deterministic in ``seed`` (buildings, trees, colours)."""
    geo = Geometry()
    pal = geo.atlas
    xmin, ymin, xmax, ymax = network.net.getBoundary()
    bounds = (xmin - 60.0, ymin - 60.0, xmax + 60.0, ymax + 60.0)

    junctions: list[tuple[str, np.ndarray]] = []
    for node in sorted(network.net.getNodes(), key=lambda n: n.getID()):
        shape = node.getShape()
        if len(shape) >= 3 and any(e.allows("passenger") for e in node.getIncoming() + node.getOutgoing()):
            try:
                tris, poly = polygon_tris(np.asarray(shape)[:, :2], Z_ROAD, f"junction '{node.getID()}'")
            except ConfigError:
                # SUMO writes zero-area outlines for dead ends and some converted junctions: such a
                # junction covers no surface of its own (its lanes are still drawn), so skip it.
                continue
            junctions.append((node.getID(), poly))
            geo.add(tris, pal.named("asphalt"), "road", PRIO_ROAD)
    drivable = drivable_raster(network.lanes, bounds, [p for _, p in junctions])

    heads = signal_heads(network)
    build_road_mesh(network.lanes, geo, drivable, stop_lanes={h.lane_id for h in heads}, seed=seed)

    # walking areas: raised corners, kerbs where they meet the asphalt
    walk_occ: list[np.ndarray] = []
    for edge in sorted(network.net.getEdges(withInternal=True), key=lambda e: e.getID()):
        if edge.getFunction() != "walkingarea":
            continue
        for lane in edge.getLanes():
            what = f"lane '{lane.getID()}'"
            tris, poly = polygon_tris(np.asarray(lane.getShape())[:, :2], Z_WALK, what)
            walk_occ.append(poly)
            geo.add(tris, pal.named("sidewalk"), layer="walk", prio=PRIO_WALK)
            ring = np.vstack([poly, poly[:1]])
            for a, b in zip(ring[:-1], ring[1:]):
                d = b - a
                length = float(np.hypot(*d))
                if length < 0.05:
                    continue
                out = np.array([d[1], -d[0]]) / length  # outside of a CCW outline
                if drivable.occupied(((a + b) / 2.0 + out * 0.4)[None])[0]:
                    geo.add(wall(np.stack([a, b]), Z_ROAD, Z_WALK), pal.named("kerb"), layer="walk", prio=PRIO_WALK)

    for head in heads:
        _head_geometry(geo, head)

    # occupancy for placing props and buildings: everything paved, with a clearance
    occ = Raster(*bounds, res=0.5)
    for lane in network.lanes:
        occ.line(lane.shape, lane.width + 1.6)
    for _, poly in junctions:
        occ.fill_poly(poly)
        occ.line(np.vstack([poly, poly[:1]]), 1.6)
    for poly in walk_occ:
        occ.fill_poly(poly)
        occ.line(np.vstack([poly, poly[:1]]), 1.6)
    for head in heads:
        occ.disk(head.position, 1.0)

    n_buildings = _buildings(network, geo, occ, seed)
    _street_props(network, geo, occ, seed)
    return StaticGeometry(geo.arrays(), heads, (xmin, ymin, xmax, ymax), n_buildings)


def _edge_right_border(edge) -> np.ndarray | None:
    lanes = sorted(edge.getLanes(), key=lambda l: l.getIndex())
    lane0 = lanes[0]
    try:
        pts = clean_polyline(np.asarray(lane0.getShape()), f"lane '{lane0.getID()}'")
    except ConfigError:
        return None
    return offset_polyline(pts, -lane0.getWidth() / 2.0)


def _street_props(network: TownNetwork, geo: Geometry, occ: Raster, seed: int) -> None:
    """Trees on the verge behind the sidewalk and street lamps on it."""
    pal = geo.atlas
    for edge in _vehicle_edges_sorted(network):
        rng = _stable_rng(seed, "props", edge.getID())
        border = _edge_right_border(edge)
        if border is None:
            continue
        total = polyline_length(border)
        s = float(rng.uniform(6.0, 18.0))
        while s < total - 6.0:
            pos, d = point_at(border, s)
            r = np.array([d[1], -d[0]])
            p = pos + r * 1.6
            if rng.random() < 0.6 and occ.poly_free(_circle(p, 0.35)):
                _tree(geo, p, rng)
                occ.disk(p, 1.0)
            s += float(rng.uniform(12.0, 28.0))
        if rng.random() < 0.6:  # street lamps on the sidewalk of some streets
            s = float(rng.uniform(12.0, 20.0))
            while s < total - 12.0:
                pos, d = point_at(border, s)
                r = np.array([d[1], -d[0]])
                _street_lamp(geo, pos - r * 0.35, d)
                s += 36.0


def _circle(c: np.ndarray, radius: float, n: int = 8) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.c_[c[0] + radius * np.cos(a), c[1] + radius * np.sin(a)]


def _tree(geo: Geometry, p: np.ndarray, rng: np.random.Generator) -> None:
    pal = geo.atlas
    h_trunk = float(rng.uniform(1.8, 2.6))
    radius = float(rng.uniform(1.0, 1.5))
    top = h_trunk + float(rng.uniform(2.2, 3.6))
    geo.add(_prism(p, 0.0, (0.3, 0.3), Z_GROUND, h_trunk + 0.3), pal.named("trunk"), anchor=p)
    # a low-poly crown: hexagonal bipyramid (12 triangles)
    ang = float(rng.uniform(0, math.pi))
    ring = _circle(p, radius, 6)
    rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    ring = (ring - p) @ rot.T + p
    zm = h_trunk + (top - h_trunk) * 0.45
    mid = np.c_[ring, np.full(6, zm)]
    apex, base = np.array([*p, top]), np.array([*p, h_trunk])
    tris = []
    for i in range(6):
        a, b = mid[i], mid[(i + 1) % 6]
        tris.append(np.stack([a, b, apex]))  # ring is CCW: outward-up faces
        tris.append(np.stack([b, a, base]))
    geo.add(np.stack(tris), pal.flat(FOLIAGE_COLORS[int(rng.integers(len(FOLIAGE_COLORS)))]), anchor=p)


def _street_lamp(geo: Geometry, p: np.ndarray, d: np.ndarray) -> None:
    pal = geo.atlas
    yaw = math.atan2(d[1], d[0])
    geo.add(_prism(p, yaw, (0.14, 0.14), Z_WALK - 0.05, 6.0), pal.named("pole"), anchor=p)
    left = np.array([-d[1], d[0]])  # towards the road
    arm_c = p + left * 0.8
    geo.add(oriented_box((*arm_c, 6.05), yaw + math.pi / 2, (1.6, 0.12, 0.1)), pal.named("pole"), anchor=p)
    geo.add(oriented_box((*(p + left * 1.45), 5.92), yaw, (0.5, 0.26, 0.12)), pal.named("street_lamp"), anchor=p)


def _buildings(network: TownNetwork, geo: Geometry, occ: Raster, seed: int) -> int:
    """Boxes along the right side of every street, never on paved areas nor on each other."""
    pal = geo.atlas
    count = 0
    for edge in _vehicle_edges_sorted(network):
        rng = _stable_rng(seed, "buildings", edge.getID())
        border = _edge_right_border(edge)
        if border is None:
            continue
        for a, b in zip(border[:-1], border[1:]):
            seg = b - a
            length = float(np.hypot(*seg))
            if length < 8.0:
                continue
            t = seg / length
            r = np.array([t[1], -t[0]])  # away from the road
            s = float(rng.uniform(0.0, 4.0))
            while s < length - 6.0:
                width = min(float(rng.uniform(9.0, 22.0)), length - s)
                if width < 7.0:
                    break
                depth = float(rng.uniform(10.0, 24.0))
                setback = float(rng.uniform(3.2, 5.0))
                tall = rng.random() < 0.12
                floors = int(rng.integers(7, 13)) if tall else int(rng.integers(2, 6))
                height = floors * 3.2 + float(rng.uniform(0.3, 1.2))
                placed = False
                for shrink in (1.0, 0.7, 0.5):
                    p0 = a + t * s + r * setback
                    w = width * (1.0 if shrink == 1.0 else 0.85)
                    dd = depth * shrink
                    fp = np.stack([p0, p0 + t * w, p0 + t * w + r * dd, p0 + r * dd])
                    if occ.poly_free(fp):
                        if signed_area(fp) < 0:
                            fp = fp[::-1]
                        _building(geo, fp, height, floors, -r, rng)
                        occ.fill_poly(fp)
                        count += 1
                        placed = True
                        width = w
                        break
                s += (width + float(rng.uniform(0.0, 2.5))) if placed else 2.0
    return count


def _facade_texture(facade: Sequence[int], window: Sequence[int], floors: int) -> np.ndarray:
    """Column (rows top-down, 0.2 m each) of a façade: wall, then ``floors`` storeys of window
    bands (1.0 m to 2.4 m above each floor), from the top of the building to the ground."""
    res = 0.2
    top = floors * FLOOR + 1.3
    rows = int(math.ceil((top - Z_GROUND) / res))
    z = top - (np.arange(rows) + 0.5) * res
    in_floor = np.mod(z, FLOOR)
    win = (z < floors * FLOOR) & (z > 0) & (in_floor > 1.0) & (in_floor < 2.4)
    img = np.where(win[:, None, None], np.asarray(window, np.uint8), np.asarray(facade, np.uint8))
    return np.broadcast_to(img, (rows, 4, 3)).copy()


def _building(geo: Geometry, fp: np.ndarray, height: float, floors: int, to_road: np.ndarray,
              rng: np.random.Generator) -> None:
    atlas = geo.atlas
    k = int(rng.integers(len(FACADE_COLORS)))
    facade_rgb = FACADE_COLORS[k]
    window_rgb = WINDOW_COLORS[int(rng.integers(len(WINDOW_COLORS)))]
    plain = atlas.flat(facade_rgb)
    region = atlas.region(("facade", facade_rgb, window_rgb, floors),
                          lambda: _facade_texture(facade_rgb, window_rgb, floors))
    h, w = atlas.size(region)
    top = floors * FLOOR + 1.3
    anchor = fp.mean(axis=0)
    ring = np.vstack([fp, fp[:1]])
    for i in range(len(fp)):
        a, b = ring[i], ring[i + 1]
        d = b - a
        out = np.array([d[1], -d[0]]) / max(float(np.hypot(*d)), 1e-9)
        tris = wall(np.stack([a, b]), Z_GROUND, height)
        if float(np.dot(out, to_road)) > 0.9:  # street façade: window bands from the texture
            uv = np.stack([np.full(tris.shape[:2], w / 2.0), (top - tris[..., 2]) / 0.2], axis=-1)
            geo.add(tris, region, prio=PRIO_BUILDING, anchor=anchor, uv=uv)
        else:
            geo.add(tris, plain, prio=PRIO_BUILDING, anchor=anchor)
    # no roof: the camera (1.4 m) never sees above a building


# --------------------------------------------------------------------------- tiles and .obj files
@dataclass(frozen=True)
class TileMesh:
    """One tile's mesh of one layer: file name, triangle count and world bounds (xmin, ymin, zmin, xmax, ymax, zmax)."""

    key: str
    layer: str
    file: str
    n_tris: int
    bounds: tuple[float, float, float, float, float, float]


def split_tiles(arrays: dict[str, np.ndarray]) -> dict[tuple[int, int, int], np.ndarray]:
    """Triangle indices per (tile ix, tile iy, layer), each sorted by draw priority (stable)."""
    tiles = np.floor(arrays["anchor"] / TILE_SIZE).astype(np.int64)
    out: dict[tuple[int, int, int], np.ndarray] = {}
    order = np.lexsort((np.arange(len(tiles)), arrays["prio"], arrays["layer"], tiles[:, 1], tiles[:, 0]))
    keys = np.c_[tiles[order], arrays["layer"][order]]
    if len(order) == 0:
        return out
    change = np.r_[True, np.any(keys[1:] != keys[:-1], axis=1)]
    starts = np.nonzero(change)[0]
    ends = np.r_[starts[1:], len(order)]
    for s, e in zip(starts, ends):
        out[(int(keys[s, 0]), int(keys[s, 1]), int(keys[s, 2]))] = order[s:e]
    return out


def obj_text(tris: np.ndarray, uv: np.ndarray) -> str:
    """Wavefront OBJ of flat-shaded triangles (T, 3, 3) with texture coordinates (T, 3, 2)."""
    tris = np.asarray(tris, np.float64)
    nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    length = np.linalg.norm(nrm, axis=1)
    keep = length > 1e-9
    tris, nrm, uv = tris[keep], nrm[keep] / length[keep, None], np.asarray(uv, np.float64)[keep]
    buf = io.StringIO()
    buf.write(f"# aco-bench town tile\nmtllib {MTL_FILE}\nusemtl atlas\n")
    np.savetxt(buf, tris.reshape(-1, 3), fmt="v %.3f %.3f %.3f")
    np.savetxt(buf, uv.reshape(-1, 2), fmt="vt %.6f %.6f")
    np.savetxt(buf, nrm, fmt="vn %.4f %.4f %.4f")
    n = len(tris)
    v = np.arange(1, 3 * n + 1).reshape(n, 3)
    vn = np.arange(1, n + 1)[:, None].repeat(3, axis=1)
    faces = np.stack([v, v, vn], axis=2).reshape(n, 9)
    np.savetxt(buf, faces, fmt="f %d/%d/%d %d/%d/%d %d/%d/%d")
    return buf.getvalue()
