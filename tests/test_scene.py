"""The pybullet camera world: real pybullet (TinyRenderer), the shipped town01, no mocks."""

from __future__ import annotations

import math
import re
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pytest

from aco_bench.errors import ConfigError, SimulatorError, UnknownNameError
from aco_bench.world.camera import CameraConfig, project_points
from aco_bench.world.meshes import build_road_mesh
from aco_bench.world.network import LaneGeom, TownNetwork, town_network_path
from aco_bench.world.scenario import load_town
from aco_bench.world.scene import LAMP_RGB, TownScene, check_egl, measure_raw_render_fps
from aco_bench.world.types import ActorState, Pose2D
from aco_bench.world.viz import contact_sheet, write_mp4
from aco_bench.world.weather import load_weather, weathers_for_split

LANE = "B0B1_1"  # town01: northbound, from junction B0 to the signalised junction B1


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("scene-cache")


@pytest.fixture(scope="module")
def network(cache) -> TownNetwork:
    spec, path = load_town("town01")
    return TownNetwork(town_network_path(spec, path.parent, cache_dir=cache))


@pytest.fixture(scope="module")
def scene(network, cache):
    with TownScene(network, cache_dir=cache, weather=load_weather("clear-noon")) as s:
        yield s


def on_lane(network: TownNetwork, lane_id: str, s: float) -> Pose2D:
    """Pose ``s`` m along a straight lane (negative: from its end)."""
    shape = network.lane_shape(lane_id)
    a, b = shape[0], shape[-1]
    length = float(np.hypot(*(b - a)))
    s = s if s >= 0 else length + s
    q = a + (b - a) * (s / length)
    return Pose2D(float(q[0]), float(q[1]), math.atan2(b[1] - a[1], b[0] - a[0]))


def car_ahead(ego: Pose2D, distance: float, actor_id: str = "car", color=(200, 30, 30)) -> ActorState:
    return ActorState(actor_id, "vehicle", ego.x + distance * math.cos(ego.yaw), ego.y + distance * math.sin(ego.yaw),
                      ego.yaw, 0.0, 4.5, 1.8, 1.5, color)


def frame(scene: TownScene, ego: Pose2D, actors=(), lights=None) -> np.ndarray:
    scene.update(ego, list(actors), lights or {})
    return scene.render()


# --------------------------------------------------------------------------- images
def test_image_shape_dtype_and_renderer_name(scene, network):
    img = frame(scene, on_lane(network, LANE, 30.0))
    assert img.shape == (88, 200, 3) and img.dtype == np.uint8 and img.flags["C_CONTIGUOUS"]
    assert scene.renderer_name == "pybullet-tiny"
    assert img.std() > 10  # not a blank frame


def test_custom_resolution(network, cache):
    with TownScene(network, CameraConfig(width=64, height=48, fov_deg=90), cache_dir=cache) as s:
        img = frame(s, on_lane(network, LANE, 30.0))
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8


def test_same_seed_same_steps_byte_identical(network, cache):
    """Two scenes, same seed, same moving actors, rain on: identical frames, step after step."""
    rain = load_weather("hard-rain-noon")
    runs = []
    for _ in range(2):
        with TownScene(network, seed=3, cache_dir=cache, weather=rain) as s:
            s.reset(episode_seed=11)
            frames = []
            for k in range(5):
                ego = on_lane(network, LANE, 20.0 + 1.5 * k)
                actors = [car_ahead(ego, 12.0 - k), car_ahead(ego, 30.0 + k, "b", (20, 60, 200)),
                          ActorState("w", "pedestrian", ego.x + 3.6, ego.y + 8.0 + 0.3 * k, ego.yaw, 1.0,
                                     0.5, 0.6, 1.75, (200, 120, 60))]
                frames.append(frame(s, ego, actors, {"B1": "G" * 16}))
            runs.append(frames)
    for a, b in zip(*runs):
        assert a.tobytes() == b.tobytes()
    assert any(a.tobytes() != b.tobytes() for a, b in zip(runs[0][:-1], runs[0][1:]))


def test_vehicle_ahead_changes_the_centre_not_the_sky_corners(scene, network):
    ego = on_lane(network, LANE, 25.0)
    empty = frame(scene, ego)
    car = car_ahead(ego, 10.0)
    with_car = frame(scene, ego, [car])
    changed = np.any(np.abs(with_car.astype(int) - empty) > 8, axis=2)
    px, _ = project_points(np.array([[car.x, car.y, 0.8]]), ego, scene.camera)
    col, row = int(px[0, 0]), int(px[0, 1])
    assert 90 < col < 110 and 15 < row < 60  # the car's centre projects to the middle columns
    assert changed[row - 3:row + 4, col - 8:col + 9].mean() > 0.9
    assert not changed[:10, :20].any() and not changed[:10, -20:].any()
    # the car body is drawn in its own colour (lit by the sun), not the road's
    r, g, b = with_car[row + 4, col].astype(int)
    assert r > g + 40 and r > b + 40


def test_bodies_are_pooled_not_recreated(scene, network):
    ego = on_lane(network, LANE, 25.0)
    frame(scene, ego, [car_ahead(ego, 10.0, "a")])
    n = p.getNumBodies(physicsClientId=scene.client_id)
    for k in range(5):  # different actors each step: the same pooled body is reused
        frame(scene, ego, [car_ahead(ego, 10.0 + k, f"other{k}")])
    frame(scene, ego, [])
    assert p.getNumBodies(physicsClientId=scene.client_id) == n


def _near_head(scene: TownScene):
    return next(h for h in scene.heads if h.lane_id == LANE and h.side == "near")


@pytest.mark.parametrize("char, lamp", [("r", "red"), ("y", "yellow"), ("G", "green"), ("g", "green")])
def test_lamp_colour_follows_the_sumo_state(scene, network, char, lamp):
    head = _near_head(scene)
    ego = on_lane(network, LANE, -22.0)  # approaching the stop line: the head is up on the right
    state = ["r"] * 16
    state[head.link_index] = char
    img = frame(scene, ego, [], {head.tls_id: "".join(state)})
    for name, pos in head.lamps.items():
        px, depth = project_points(np.array([pos]), ego, scene.camera)
        col, row = int(px[0, 0]), int(px[0, 1])
        assert depth[0] > 0 and 0 <= col < 200 and 0 <= row < 88
        pixel = img[row, col].astype(int)
        lit = np.abs(pixel - np.asarray(LAMP_RGB[name])).max() < 40
        assert lit == (name == lamp), (name, pixel.tolist())


def test_lamps_go_dark_when_off(scene, network):
    head = _near_head(scene)
    ego = on_lane(network, LANE, -22.0)
    img = frame(scene, ego, [], {head.tls_id: "o" * 16})
    for name, pos in head.lamps.items():
        px, _ = project_points(np.array([pos]), ego, scene.camera)
        pixel = img[int(px[0, 1]), int(px[0, 0])].astype(int)
        assert np.abs(pixel - np.asarray(LAMP_RGB[name])).max() > 60


def test_every_weather_changes_the_image(scene, network):
    ego = on_lane(network, LANE, 30.0)
    actors = [car_ahead(ego, 12.0)]
    images = {}
    for name in weathers_for_split("train") + weathers_for_split("test"):
        scene.set_weather(load_weather(name))
        images[name] = frame(scene, ego, actors).astype(np.float32)
    scene.set_weather(load_weather("clear-noon"))
    names = sorted(images)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.abs(images[a] - images[b]).mean() > 4.0, (a, b)


def test_raw_render_benchmark_helper(scene, network):
    frame(scene, on_lane(network, LANE, 30.0))
    assert measure_raw_render_fps(scene, n=3) > 0


# --------------------------------------------------------------------------- bad input
def test_unknown_weather():
    with pytest.raises(UnknownNameError, match="known weathers: .*clear-noon"):
        load_weather("blizzard")


@pytest.mark.parametrize("field, value", [("width", 0), ("height", 0), ("width", 2000), ("height", 1025)])
def test_resolution_out_of_range_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        CameraConfig(**{field: value})


def test_unknown_renderer(network, cache):
    with pytest.raises(ConfigError, match="unknown renderer"):
        TownScene(network, renderer="vulkan", cache_dir=cache)  # type: ignore[arg-type]


def test_egl_that_cannot_start_is_a_clear_error(network, cache, monkeypatch):
    # A real failure, not a mock: libglvnd finds no EGL vendor, so pybullet's plugin cannot start
    # (it would call exit() in-process; the scene probes it in a child process first).
    monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/no_vendor.json")
    with pytest.raises(SimulatorError, match="EGL"):
        TownScene(network, renderer="egl", cache_dir=cache)


def test_egl_renders_where_it_loads(network, cache):
    try:
        check_egl()
    except SimulatorError as exc:
        pytest.skip(f"EGL not available here: {exc}")
    with TownScene(network, renderer="egl", cache_dir=cache) as s:
        img = frame(s, on_lane(network, LANE, 30.0), [car_ahead(on_lane(network, LANE, 30.0), 10.0)])
    assert s.renderer_name == "pybullet-egl"
    assert img.shape == (88, 200, 3) and img.std() > 10


def test_degenerate_lane_is_named():
    lane = LaneGeom("ghost_0", "ghost", np.array([[5.0, 5.0], [5.0, 5.0]]), 3.2, False, True, False)
    with pytest.raises(ConfigError, match="ghost_0"):
        build_road_mesh([lane])


def test_town_with_broken_lane_geometry_names_the_lane(network, tmp_path):
    text = Path(network.net_file).read_text()
    broken, n = re.subn(r'(<lane id="B0B1_1" [^>]*shape=")[^"]*(")', r"\g<1>111.60,9.20 111.60,9.20\g<2>", text)
    assert n == 1
    net_file = tmp_path / "broken.net.xml"
    net_file.write_text(broken)
    with pytest.raises(ConfigError, match="B0B1_1"):
        TownScene(TownNetwork(net_file), cache_dir=tmp_path)


# --------------------------------------------------------------------------- looking at it
def test_contact_sheet_and_mp4(tmp_path):
    frames = [np.full((88, 200, 3), 40 * k, np.uint8) for k in range(5)]
    sheet = contact_sheet(frames, cols=3, labels=[f"f{k}" for k in range(5)])
    assert sheet.dtype == np.uint8 and sheet.shape[1] > 3 * 200 and sheet.shape[0] > 2 * 88
    path = write_mp4(frames, tmp_path / "clip.mp4", fps=10)
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 5 and not list(tmp_path.glob(".*tmp*"))
    with pytest.raises(ConfigError):
        contact_sheet(frames, cols=2, labels=["just one"])
