"""Looking at the camera world: contact sheets, MP4 clips and the per-weather sheets of the docs.

``render_weather_sheets`` places a few cars and pedestrians along the streets of a town and
renders every weather preset from several driver's-seat poses; the sheets in ``docs/img`` are
made with it (``python -c "from aco_bench.world.viz import render_weather_sheets; render_weather_sheets('docs/img')"``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from aco_bench.errors import ConfigError, SimulatorError
from aco_bench.utils.io import atomic_path, atomic_write_bytes
from aco_bench.world.types import ActorState, Pose2D

LABEL_H = 14  # [px] label strip above each frame (at scale 1)


def contact_sheet(frames: Sequence[np.ndarray], cols: int, labels: Sequence[str] | None = None,
                  scale: int = 1, title: str | None = None) -> np.ndarray:
    """A grid of frames (each (H, W, 3) uint8 RGB, same size) → one (H', W', 3) uint8 RGB image.

    ``labels``: one caption per frame (drawn on a dark strip above it); ``scale``: integer
    nearest-neighbour upscaling of each frame; ``title``: a caption strip across the top.
    """
    if not frames:
        raise ConfigError("contact_sheet: no frames")
    if cols < 1:
        raise ConfigError(f"contact_sheet: cols must be at least 1, got {cols}")
    if labels is not None and len(labels) != len(frames):
        raise ConfigError(f"contact_sheet: {len(labels)} labels for {len(frames)} frames")
    h, w = frames[0].shape[:2]
    for f in frames:
        if f.shape != frames[0].shape or f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3:
            raise ConfigError(f"contact_sheet: frames must all be (H, W, 3) uint8 of one size, got {f.shape} {f.dtype}")
    scale = max(1, int(scale))
    fh, fw = h * scale, w * scale
    lab = (LABEL_H * scale) if labels is not None else 0
    rows = int(math.ceil(len(frames) / cols))
    top = LABEL_H * scale + 4 if title else 0
    pad = 2
    sheet = np.full((top + rows * (fh + lab + pad) + pad, cols * (fw + pad) + pad, 3), 24, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    fs = 0.33 * scale
    if title:
        cv2.putText(sheet, title, (pad + 2, top - 5 * scale), font, fs * 1.15, (235, 235, 235), 1, cv2.LINE_AA)
    for i, frame in enumerate(frames):
        r, c = divmod(i, cols)
        y = top + pad + r * (fh + lab + pad)
        x = pad + c * (fw + pad)
        if labels is not None:
            cv2.putText(sheet, str(labels[i]), (x + 2, y + lab - 4 * scale), font, fs, (220, 220, 220), 1, cv2.LINE_AA)
        big = frame if scale == 1 else cv2.resize(frame, (fw, fh), interpolation=cv2.INTER_NEAREST)
        sheet[y + lab:y + lab + fh, x:x + fw] = big
    return sheet


def write_png(image: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG, atomically."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise SimulatorError(f"could not encode {path} as PNG")
    atomic_write_bytes(path, buf.tobytes())
    return Path(path)


def write_mp4(frames: Sequence[np.ndarray], path: str | os.PathLike[str], fps: float = 10.0) -> Path:
    """Write RGB frames ((H, W, 3) uint8, one size) to an MP4 (mp4v) with OpenCV, atomically."""
    if not frames:
        raise ConfigError("write_mp4: no frames")
    h, w = frames[0].shape[:2]
    final = Path(path)
    with atomic_path(final) as tmp:  # the temporary name keeps '.mp4', which picks the container
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
        if not writer.isOpened():
            raise SimulatorError(f"OpenCV could not open an MP4 writer for {final}")
        try:
            for f in frames:
                if f.shape[:2] != (h, w):
                    raise ConfigError(f"write_mp4: frame of shape {f.shape} in a {h}×{w} video")
                writer.write(cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2BGR))
        finally:
            writer.release()
        if tmp.stat().st_size == 0:
            raise SimulatorError(f"OpenCV wrote an empty video for {final}")
    return final


# --------------------------------------------------------------------------- the docs' sheets
def _on_lane(lanes: dict, lane_id: str, s: float, lateral: float = 0.0) -> tuple[float, float, float]:
    """(x, y, yaw) ``s`` metres along a lane's centre line (negative: from its end), shifted left."""
    shape = np.asarray(lanes[lane_id].shape, np.float64)
    seg = np.diff(shape, axis=0)
    cum = np.r_[0.0, np.cumsum(np.hypot(*seg.T))]
    s = s if s >= 0 else cum[-1] + s
    i = int(np.clip(np.searchsorted(cum, s) - 1, 0, len(seg) - 1))
    t = (s - cum[i]) / max(cum[i + 1] - cum[i], 1e-9)
    x, y = shape[i] + seg[i] * t
    yaw = math.atan2(seg[i][1], seg[i][0])
    return float(x - math.sin(yaw) * lateral), float(y + math.cos(yaw) * lateral), yaw


def demo_views(network) -> list[tuple[str, Pose2D, list[ActorState], dict[str, str]]]:
    """Driver's-seat views of town01 (grid, 110 m blocks) with traffic: (label, ego, actors, lights)."""
    lanes = {l.lane_id: l for l in network.lanes}
    needed = ["B0B1_1", "B1B0_1", "B1B2_1", "A1B1_1", "B1A1_1", "C1B1_1", "B1C1_1", "C1C2_1", "D1C1_1"]
    missing = [l for l in needed if l not in lanes]
    if missing:
        raise ConfigError(f"demo views need town01's lanes; missing {', '.join(missing)}")

    def car(aid: str, lane: str, s: float, color: tuple[int, int, int], size=(4.5, 1.8, 1.5)) -> ActorState:
        x, y, yaw = _on_lane(lanes, lane, s)
        return ActorState(aid, "vehicle", x, y, yaw, 5.0, *size, color)

    def walker(aid: str, lane: str, s: float, lateral: float = 0.0, turn: float = 0.0) -> ActorState:
        x, y, yaw = _on_lane(lanes, lane, s, lateral)
        return ActorState(aid, "pedestrian", x, y, yaw + turn, 1.2, 0.5, 0.6, 1.75, (200, 120, 60))

    traffic = [
        car("c1", "B0B1_1", 62.0, (180, 30, 30)),
        car("c2", "B1B0_1", 30.0, (30, 70, 170), (5.2, 2.0, 2.1)),
        car("c3", "B1B0_1", 58.0, (230, 230, 225)),
        car("c4", "C1B1_1", -12.0, (40, 40, 45)),
        car("c5", "A1B1_1", 40.0, (200, 170, 40), (3.9, 1.7, 1.45)),
        car("c6", "B1B2_1", 25.0, (90, 140, 90)),
        car("c7", "B1A1_1", 50.0, (150, 150, 160)),
        car("c8", "C1C2_1", 30.0, (120, 40, 120)),
        car("c9", "D1C1_1", 50.0, (210, 90, 40)),
        walker("p1", "B0B1_0", 70.0), walker("p2", "B1B0_0", 55.0, turn=math.pi),
        walker("p3", "A1B1_0", 88.0), walker("p4", "B1A1_0", 30.0, 0.3),
        walker("p5", "C1B1_0", 20.0), walker("p6", "B1B2_0", 12.0, -0.2),
    ]
    def lights(green_from: Sequence[str]) -> dict[str, str]:
        """Green for the links of the given approach lanes at every light, red for the rest."""
        states = {}
        for tls in network.net.getTrafficLights():
            n = 1 + max(int(li) for _, _, li in tls.getConnections())
            state = ["r"] * n
            for in_lane, _, li in tls.getConnections():
                if in_lane.getID() in green_from:
                    state[int(li)] = "G"
            states[tls.getID()] = "".join(state)
        return states

    ns_green = lights(("B0B1_1", "B2B1_1", "C0C1_1", "C2C1_1", "B1B2_1", "C1C2_1"))
    ew_green = lights(("A1B1_1", "C1B1_1", "B1C1_1", "D1C1_1", "C1D1_1", "A2B2_1"))
    views = []
    x, y, yaw = _on_lane(lanes, "B0B1_1", 40.0)
    views.append(("mid-block, car ahead", Pose2D(x, y, yaw), traffic, ns_green))
    x, y, yaw = _on_lane(lanes, "B0B1_1", -13.0)
    views.append(("red light ahead", Pose2D(x, y, yaw), traffic, ew_green))
    x, y, yaw = _on_lane(lanes, "B0B1_1", -4.0)
    views.append(("at the stop line", Pose2D(x, y, yaw), traffic, ew_green))
    x, y, yaw = _on_lane(lanes, "A1B1_1", 55.0)
    views.append(("pedestrians, green", Pose2D(x, y, yaw), traffic, ew_green))
    x, y, yaw = _on_lane(lanes, "C1B1_1", 30.0)
    views.append(("westbound", Pose2D(x, y, yaw), traffic, ns_green))
    x, y, yaw = _on_lane(lanes, "B1B2_1", 8.0)
    views.append(("leaving the junction", Pose2D(x, y, yaw + 0.25), traffic, ns_green))
    return views


def render_weather_sheets(out_dir: str | os.PathLike[str], town: str = "town01", seed: int = 0,
                          cache_dir: Path | None = None, scale: int = 2, cols: int = 3) -> list[Path]:
    """Write ``<out_dir>/weather_<name>.png``: one contact sheet of :func:`demo_views` per weather."""
    from aco_bench.world.network import TownNetwork, town_network_path
    from aco_bench.world.scenario import load_town
    from aco_bench.world.scene import TownScene
    from aco_bench.world.weather import load_weather, weathers_for_split

    spec, path = load_town(town)
    network = TownNetwork(town_network_path(spec, path.parent, cache_dir))
    views = demo_views(network)
    out = []
    with TownScene(network, seed=seed, cache_dir=cache_dir) as scene:
        for split in ("train", "test"):
            for name in weathers_for_split(split):
                weather = load_weather(name)
                scene.set_weather(weather)
                scene.reset()
                frames = []
                for _, ego, actors, lights in views:
                    scene.update(ego, actors, lights)
                    frames.append(scene.render())
                sheet = contact_sheet(frames, cols, [v[0] for v in views], scale=scale,
                                      title=f"{name} ({split} weather) - {town}, {scene.renderer_name}")
                out.append(write_png(sheet, Path(out_dir) / f"weather_{name}.png"))
    return out
