"""Procedural driving frames whose optical flow really carries the steering (a stand-in until the sim exists).

Each *drive* is a kinematic bicycle following a smooth random steering signal at 10 Hz (straight
stretches and turns of random sharpness). The road is laid along the driven path, the car keeping
the right lane. A pinhole camera (1.5 m high, 90° horizontal field of view) sees:

- a world-fixed textured ground plane: grass, asphalt, solid edge lines and a dashed centre line;
- distant mountains and clouds as functions of world azimuth (pure rotation in the flow);
- per-drive random colours, brightness and fog (the "weathers plus randomised colours").

Between consecutive frames the camera moves forward by ``v·dt`` and yaws by
``-v·tan(steer·δmax)/L·dt``, so dense flow shows forward expansion plus a horizontal rotation
whose size and sign give the steering; the curving road ahead shows it in a single frame.
Everything is numpy + opencv, deterministic given the seed. Images are rendered at 2× and
area-downsampled (antialiasing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator

import cv2
import numpy as np
from scipy.spatial import cKDTree

from aco_bench.pretrain.corpus import FramePair, Role, Size, drive_schedule

SIM_HZ = 10.0  # simulation / labelled-pair rate [Hz]
WHEELBASE = 2.7  # [m]
MAX_STEER = 0.5  # front-wheel angle at |steer| = 1 [rad]
CAMERA_HEIGHT = 1.5  # [m]
FOV = np.deg2rad(90.0)  # horizontal field of view [rad]
HORIZON = 0.42  # horizon row as a fraction of the image height
LANE_WIDTH = 3.5  # [m]; the road has two lanes, the car drives in the right one
TEXEL = 0.05  # ground texture resolution [m / texel]
_ROLE_CODE = {"corpus": 1, "labelled": 2, "probe": 3}
_VERSION = 1


@dataclass(frozen=True)
class Look:
    """One drive's appearance (colours are RGB in [0, 1])."""

    sky_top: np.ndarray
    sky_horizon: np.ndarray
    fog: np.ndarray
    fog_distance: float  # [m]
    grass: np.ndarray
    road: np.ndarray
    line: np.ndarray
    mountain: np.ndarray
    brightness: float
    mountain_coef: np.ndarray  # (K, 3): harmonic, amplitude [rad], phase
    cloud_coef: np.ndarray  # (K, 4): az freq, el freq, phase, weight
    ground_tex: np.ndarray  # (S, S) float32 in [0, 1], world-fixed noise
    road_tex: np.ndarray


@dataclass(frozen=True)
class Drive:
    """A 10 Hz trajectory; ``steer[i]`` is applied from step i to i+1."""

    x: np.ndarray  # [m]
    y: np.ndarray  # [m]
    yaw: np.ndarray  # [rad], counter-clockwise from +x
    steer: np.ndarray  # [-1, 1], positive = right
    centre: np.ndarray  # (M, 2) road centre line, densely resampled [m]
    centre_tangent: np.ndarray  # (M, 2) unit
    centre_s: np.ndarray  # (M,) arc length [m]


def _noise_texture(rng: np.random.Generator, size: int = 512) -> np.ndarray:
    tex = np.zeros((size, size), np.float32)
    for scale, weight in ((1, 0.35), (4, 0.3), (16, 0.25), (48, 0.1)):
        n = rng.random((size // scale + 1, size // scale + 1)).astype(np.float32)
        n = cv2.resize(n, (size, size), interpolation=cv2.INTER_CUBIC if scale > 1 else cv2.INTER_NEAREST)
        tex += weight * n
    tex -= tex.min()
    return tex / max(float(tex.max()), 1e-6)


def random_look(rng: np.random.Generator) -> Look:
    """Random weather + colours: day / overcast / dusk / fog, random grass, road and line colours."""
    weather = rng.choice(["clear", "overcast", "dusk", "fog", "night"], p=[0.35, 0.25, 0.15, 0.15, 0.10])
    jitter = lambda c, s=0.08: np.clip(np.asarray(c, np.float32) + rng.normal(0, s, 3), 0, 1).astype(np.float32)
    if weather == "clear":
        sky_top, sky_h, fog_d, bright = jitter([0.25, 0.45, 0.85]), jitter([0.7, 0.8, 0.95]), rng.uniform(150, 400), 1.0
    elif weather == "overcast":
        g = rng.uniform(0.55, 0.8)
        sky_top, sky_h, fog_d, bright = jitter([g, g, g + 0.03], 0.03), jitter([g + 0.1] * 3, 0.03), rng.uniform(80, 200), 0.85
    elif weather == "dusk":
        sky_top, sky_h, fog_d, bright = jitter([0.25, 0.2, 0.45]), jitter([0.95, 0.55, 0.3]), rng.uniform(100, 300), 0.7
    elif weather == "fog":
        sky_top, sky_h, fog_d, bright = jitter([0.75] * 3, 0.03), jitter([0.8] * 3, 0.03), rng.uniform(25, 60), 0.9
    else:
        sky_top, sky_h, fog_d, bright = jitter([0.02, 0.03, 0.08], 0.02), jitter([0.1, 0.1, 0.18], 0.03), rng.uniform(40, 100), 0.45
    grass = jitter(rng.choice(np.array([[0.25, 0.5, 0.2], [0.45, 0.4, 0.25], [0.6, 0.55, 0.4], [0.35, 0.35, 0.3], [0.85, 0.85, 0.9]])), 0.06)
    road = jitter([rng.uniform(0.2, 0.5)] * 3, 0.04)
    line = jitter(rng.choice(np.array([[0.95, 0.95, 0.95], [0.95, 0.8, 0.2]])), 0.04)
    mountain = jitter([0.3, 0.35, 0.4], 0.1)
    k = np.arange(1, 13)
    mountain_coef = np.stack([k, rng.uniform(0, 0.05, 12) / np.sqrt(k), rng.uniform(0, 2 * np.pi, 12)], 1)
    cloud_coef = np.stack(
        [rng.integers(2, 20, 8), rng.uniform(5, 30, 8), rng.uniform(0, 2 * np.pi, 8), rng.uniform(0.3, 1.0, 8)], 1
    )
    return Look(
        sky_top, sky_h, sky_h.copy(), float(fog_d), grass, road, line, mountain, float(bright),
        mountain_coef.astype(np.float32), cloud_coef.astype(np.float32), _noise_texture(rng), _noise_texture(rng),
    )


def simulate_drive(rng: np.random.Generator, seconds: float, lookahead_s: float = 14.0) -> Drive:
    """Integrate the bicycle model at 10 Hz for ``seconds`` (+ ``lookahead_s`` of road beyond the end)."""
    n = int(round((seconds + lookahead_s) * SIM_HZ)) + 2
    dt = 1.0 / SIM_HZ
    target = np.zeros(n, np.float64)
    i = 0
    while i < n:
        if rng.random() < 0.5:
            length, value = rng.uniform(2.0, 6.0), rng.normal(0.0, 0.03)
        else:
            length, value = rng.uniform(1.5, 4.0), rng.choice([-1.0, 1.0]) * rng.uniform(0.08, 0.7)
        j = min(n, i + int(length * SIM_HZ))
        target[i:j] = value
        i = j
    steer = np.zeros(n, np.float64)
    s, ou = 0.0, 0.0
    alpha = dt / 0.4  # first-order lag towards the target, 0.4 s time constant
    for t in range(n):
        ou += -ou * dt / 0.5 + rng.normal(0, 0.02)
        s += alpha * (target[t] - s)
        steer[t] = np.clip(s + ou, -1.0, 1.0)
    speed = np.clip(rng.uniform(5.0, 10.0) + np.cumsum(rng.normal(0, 0.05, n)), 3.0, 12.0)
    x, y, yaw = np.zeros(n), np.zeros(n), np.zeros(n)
    yaw[0] = rng.uniform(-np.pi, np.pi)
    for t in range(n - 1):
        x[t + 1] = x[t] + speed[t] * np.cos(yaw[t]) * dt
        y[t + 1] = y[t] + speed[t] * np.sin(yaw[t]) * dt
        yaw[t + 1] = yaw[t] - speed[t] / WHEELBASE * np.tan(steer[t] * MAX_STEER) * dt
    wander = np.convolve(rng.normal(0, 0.25, n + 40), np.ones(41) / np.sqrt(41), mode="valid")[:n] * 0.5
    offset = LANE_WIDTH / 2 + np.clip(wander, -0.6, 0.6)  # road centre lies this far to the car's left
    left = np.stack([-np.sin(yaw), np.cos(yaw)], 1)
    centre = np.stack([x, y], 1) + offset[:, None] * left
    seg = np.linalg.norm(np.diff(centre, axis=0), axis=1)
    s_raw = np.concatenate([[0.0], np.cumsum(seg)])
    s_dense = np.arange(0.0, s_raw[-1], 0.4)
    dense = np.stack([np.interp(s_dense, s_raw, centre[:, 0]), np.interp(s_dense, s_raw, centre[:, 1])], 1)
    tangent = np.gradient(dense, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    return Drive(x, y, yaw, steer.astype(np.float32), dense, tangent, s_dense)


class _Renderer:
    """Renders one drive's frames at a fixed output size."""

    def __init__(self, drive: Drive, look: Look, size: Size, supersample: int = 2) -> None:
        self.drive, self.look = drive, look
        h, w = size
        self.out_size = (w, h)
        H, W = h * supersample, w * supersample
        self.f = (W / 2) / np.tan(FOV / 2)
        cx, cy = W / 2, HORIZON * H
        u, v = np.meshgrid(np.arange(W) + 0.5 - cx, np.arange(H) + 0.5 - cy)
        self.ground = v > 0.5
        gv = np.maximum(v[self.ground], 0.5)
        self.Z = (self.f * CAMERA_HEIGHT / gv).astype(np.float64)  # forward distance [m]
        self.X = u[self.ground] * self.Z / self.f  # right offset [m]
        self.az_off = -np.arctan(u[~self.ground] / self.f)  # azimuth relative to heading [rad]
        self.el = np.arctan(-v[~self.ground] / self.f)  # elevation [rad]
        self.shape = (H, W)
        self.tree = cKDTree(drive.centre)
        self.fog_ground = np.exp(-self.Z / look.fog_distance)[:, None].astype(np.float32)

    def render(self, t: int) -> np.ndarray:
        d, L = self.drive, self.look
        cx, cy, yaw = d.x[t], d.y[t], d.yaw[t]
        c, s = np.cos(yaw), np.sin(yaw)
        px = cx + self.Z * c + self.X * s  # right vector = (sin yaw, -cos yaw)
        py = cy + self.Z * s - self.X * c
        pts = np.stack([px, py], 1)
        _, j = self.tree.query(pts, k=1, distance_upper_bound=80.0)
        j = np.minimum(j, len(d.centre) - 1)
        rel = pts - d.centre[j]
        tan = d.centre_tangent[j]
        lateral = rel[:, 0] * -tan[:, 1] + rel[:, 1] * tan[:, 0]  # left positive [m]
        along = d.centre_s[j] + (rel * tan).sum(1)
        tx = (px / TEXEL).astype(np.float32)
        ty = (py / TEXEL).astype(np.float32)
        g_tex = cv2.remap(L.ground_tex, tx[:, None], ty[:, None], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)[:, 0]
        r_tex = cv2.remap(L.road_tex, tx[:, None] * 0.5, ty[:, None] * 0.5, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)[:, 0]
        col = L.grass[None] * (0.55 + 0.9 * g_tex[:, None])
        on_road = np.abs(lateral) < LANE_WIDTH
        col[on_road] = L.road[None] * (0.8 + 0.4 * r_tex[on_road, None])
        edge = np.abs(np.abs(lateral) - (LANE_WIDTH - 0.25)) < 0.08
        dash = (np.abs(lateral) < 0.08) & (np.mod(along, 9.0) < 3.0)
        col[edge | dash] = L.line[None] * (0.85 + 0.15 * r_tex[edge | dash, None])
        col = self.fog_ground * col + (1 - self.fog_ground) * L.fog[None]

        az = yaw + self.az_off
        el = self.el
        mc = L.mountain_coef
        ridge = 0.015 + np.abs((mc[None, :, 1] * np.sin(mc[None, :, 0] * az[:, None] + mc[None, :, 2])).sum(1))
        sky_frac = np.clip(el / 0.6, 0, 1)[:, None]
        sky = (1 - sky_frac) * L.sky_horizon[None] + sky_frac * L.sky_top[None]
        cc = L.cloud_coef
        cloud = (cc[None, :, 3] * np.sin(cc[None, :, 0] * az[:, None] + cc[None, :, 1] * el[:, None] + cc[None, :, 2])).sum(1)
        cloud = np.clip((cloud - 1.0) / 1.5, 0, 1)[:, None] * np.clip(el / 0.05, 0, 1)[:, None]
        sky = (1 - 0.7 * cloud) * sky + 0.7 * cloud * np.array([0.95, 0.95, 0.97], np.float32)
        mountain = el < ridge
        shade = 0.75 + 0.25 * np.sin(23 * az + 40 * el)[:, None]
        sky[mountain] = (0.6 * L.mountain[None] * shade[mountain] + 0.4 * L.fog[None])

        img = np.empty(self.shape + (3,), np.float32)
        img[self.ground] = col
        img[~self.ground] = sky
        img = np.clip(img * L.brightness, 0, 1)
        small = cv2.resize(img, self.out_size, interpolation=cv2.INTER_AREA)
        return (small * 255 + 0.5).astype(np.uint8)


class SyntheticDrives:
    """A :class:`~aco_bench.pretrain.corpus.PairSource` of procedural drives.

    ``role='corpus'``: one pair per ``1/sample_hz`` s of driving (steer kept as hidden ground truth);
    ``'labelled'`` / ``'probe'``: every consecutive 10 Hz pair with its steer. Each role draws its
    own drives (``seed`` and role seed the generator), so no drive is in two roles.
    """

    kind = "synthetic"

    def __init__(self, role: Role, n_drives: int, seconds: float, seed: int = 0, sample_hz: float = 1.0, pair_dt: float = 0.1) -> None:
        self._gap, self._period = drive_schedule(self.kind, role, n_drives, seconds, sample_hz, pair_dt, SIM_HZ)
        self.role, self.n_drives, self.seconds, self.seed = role, int(n_drives), float(seconds), int(seed)
        self.sample_hz, self.pair_dt = float(sample_hz), float(pair_dt)

    def identity(self) -> dict[str, Any]:
        return {
            "kind": self.kind, "version": _VERSION, "role": self.role, "n_drives": self.n_drives,
            "seconds": self.seconds, "seed": self.seed, "sample_hz": self.sample_hz if self.role == "corpus" else SIM_HZ,
            "pair_dt": self.pair_dt,
        }

    def _steps(self) -> int:
        return int(round(self.seconds * SIM_HZ))

    def approx_len(self) -> int:
        return self.n_drives * len(range(0, self._steps(), self._period))

    def pairs(self, size: Size) -> Iterator[FramePair]:
        for d in range(self.n_drives):
            rng = np.random.default_rng([self.seed, _ROLE_CODE[self.role], d])
            look = random_look(rng)
            drive = simulate_drive(rng, self.seconds)
            renderer = _Renderer(drive, look, size)
            cache: dict[int, np.ndarray] = {}
            for t in range(0, self._steps(), self._period):
                frame = cache.pop(t, None)
                if frame is None:
                    frame = renderer.render(t)
                nxt = renderer.render(t + self._gap)
                cache = {t + self._gap: nxt}
                yield FramePair(frame, nxt, d, t / SIM_HZ, float(drive.steer[t:t + self._gap].mean()))
