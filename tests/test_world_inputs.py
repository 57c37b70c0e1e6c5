"""Bad input gets a clear error naming what was wrong; users can bring their own towns."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from aco_bench.errors import ConfigError, SimulatorError, UnknownNameError
from aco_bench.utils.io import atomic_path
from aco_bench.world.env import TownEnv
from aco_bench.world.network import TownNetwork, generated_network_path, sumo_binary
from aco_bench.world.routegen import generate_route_sets, write_routes
from aco_bench.world.scenario import GeneratedNetwork, load_scenario, load_town
from helpers import pursuit_action

SCENARIO = "name: {name}\ntown: {town}\nrole: train\ndensity: {density}\nsuite: straight\nweathers: train\n"


def _write(path: Path, text: str) -> str:
    path.write_text(text)
    return str(path)


def test_unknown_scenario_lists_known_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        load_scenario("town99-navigation")
    assert "town01-navigation" in str(err.value) and "town02-straight" in str(err.value)


def test_unknown_town_lists_known_ones(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.yaml", SCENARIO.format(name="s", town="town77", density="empty"))
    with pytest.raises(UnknownNameError, match="known towns: town01, town02"):
        load_scenario(path)


@pytest.mark.parametrize("text,expected", [
    ("name: s\ntown: town01\nrole: train\ndensity: empty\nweathers: train\n", r"s\.yaml: suite: missing field"),
    (SCENARIO.format(name="s", town="town01", density="empty") + "densty: regular\n", r"s\.yaml: densty: unknown field"),
    (SCENARIO.format(name="s", town="town01", density="heavy"), r"s\.yaml: density: Input should be 'empty'"),
    ("- just\n- a list\n", r"s\.yaml: expected a mapping"),
    ("name: [unclosed\n", r"s\.yaml: not valid YAML"),
])
def test_bad_scenario_yaml_names_file_and_field(tmp_path: Path, text: str, expected: str) -> None:
    with pytest.raises(ConfigError, match=expected):
        load_scenario(_write(tmp_path / "s.yaml", text))


def test_bad_town_yaml(tmp_path: Path) -> None:
    _write(tmp_path / "t.yaml", "name: t\ngenerate:\n  layout: {kind: grid, x_number: 1, y_number: 3, length: 100}\n")
    with pytest.raises(ConfigError, match=r"t\.yaml: generate\.layout\.grid\.x_number"):
        load_town(str(tmp_path / "t.yaml"))
    _write(tmp_path / "t2.yaml", "name: t2\n")
    with pytest.raises(ConfigError, match="exactly one of 'generate'"):
        load_town(str(tmp_path / "t2.yaml"))


def test_missing_and_unparsable_net_files(tmp_path: Path) -> None:
    _write(tmp_path / "town.yaml", "name: town\nnet_file: nowhere.net.xml\n")
    path = _write(tmp_path / "s.yaml", SCENARIO.format(name="s", town="town.yaml", density="empty"))
    with pytest.raises(ConfigError, match="net_file not found: .*nowhere.net.xml"):
        TownEnv(path)
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge id='x'>")
    with pytest.raises(ConfigError, match="bad.net.xml: not a readable SUMO network"):
        TownNetwork(bad)


def test_sumo_binaries_missing(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # A machine without eclipse-sumo: no SUMO_HOME, no importable `sumo` package, nothing on PATH.
    monkeypatch.setenv("SUMO_HOME", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setitem(sys.modules, "sumo", None)
    with pytest.raises(SimulatorError, match="SUMO binary 'netgenerate' not found.*pip install eclipse-sumo"):
        sumo_binary("netgenerate")


def _disconnected_net(tmp_path: Path) -> Path:
    """Two roads that share no junction, built with SUMO's netconvert from plain XML."""
    (tmp_path / "n.nod.xml").write_text(
        '<nodes><node id="a" x="0" y="0"/><node id="b" x="200" y="0"/>'
        '<node id="c" x="0" y="300"/><node id="d" x="200" y="300"/></nodes>')
    (tmp_path / "n.edg.xml").write_text(
        '<edges><edge id="ab" from="a" to="b" numLanes="1" speed="10"/>'
        '<edge id="cd" from="c" to="d" numLanes="1" speed="10"/></edges>')
    out = tmp_path / "two.net.xml"
    subprocess.run([sumo_binary("netconvert"), "-n", str(tmp_path / "n.nod.xml"), "-e", str(tmp_path / "n.edg.xml"),
                    "-o", str(out), "--no-warnings"], check=True, capture_output=True)
    return out


def test_unreachable_route_is_an_error(tmp_path: Path) -> None:
    net = _disconnected_net(tmp_path)
    _write(tmp_path / "two.yaml", f"name: two\nnet_file: {net.name}\nroutes:\n  straight:\n"
           "  - {start: ab, start_pos: 10, goal: cd, goal_pos: 100}\n")
    path = _write(tmp_path / "s.yaml", SCENARIO.format(name="s", town="two.yaml", density="empty"))
    env = TownEnv(path, camera=None)
    try:
        with pytest.raises(ConfigError, match="'ab' to 'cd' is unreachable"):
            env.reset(seed=0)
    finally:
        env.close()
    _write(tmp_path / "two.yaml", f"name: two\nnet_file: {net.name}\nroutes:\n  straight:\n"
           "  - {start: zz, start_pos: 10, goal: cd, goal_pos: 100}\n")
    env = TownEnv(path, camera=None)
    try:
        with pytest.raises(ConfigError, match="start edge 'zz' is not a road"):
            env.reset(seed=0)
    finally:
        env.close()


def test_unknown_reset_option_and_route_index() -> None:
    env = TownEnv("town01-straight", camera=None)
    try:
        with pytest.raises(ValueError, match="unknown reset option"):
            env.reset(seed=0, options={"weathr": "x"})
        with pytest.raises(ValueError, match="route index 99 out of range"):
            env.reset(seed=0, options={"route": 99})
    finally:
        env.close()


def test_network_cache_is_reused_and_written_atomically(tmp_path: Path) -> None:
    gen = GeneratedNetwork.model_validate({"layout": {"kind": "grid", "x_number": 3, "y_number": 3, "length": 80}})
    first = generated_network_path(gen, tmp_path)
    mtime = first.stat().st_mtime_ns
    assert generated_network_path(gen, tmp_path) == first and first.stat().st_mtime_ns == mtime
    assert [p.name for p in first.parent.iterdir()] == [first.name]  # no temporary left behind
    target = tmp_path / "x.net.xml"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert not target.exists() and not list(tmp_path.glob(".x*"))


def test_user_network_multilane_no_sidewalks(tmp_path: Path) -> None:
    """A network like a converted city: multi-lane roads, irregular junctions, no sidewalks."""
    net = tmp_path / "city.net.xml"
    subprocess.run([sumo_binary("netgenerate"), "--rand", "--rand.iterations=60", "--seed=4", "-L", "2",
                    "--rand.min-distance=60", "--rand.max-distance=150", "--tls.guess", "--no-turnarounds",
                    "-o", str(net), "--no-warnings"], check=True, capture_output=True)
    town = tmp_path / "city.yaml"
    _write(town, "# a user's town\nname: city\nnet_file: city.net.xml\n")
    spec, _ = load_town(str(town))
    routes = generate_route_sets(TownNetwork(net), seed=1, per_set=3)
    write_routes(town, routes)
    assert load_town(str(town))[0].routes["straight"] == routes["straight"]
    assert town.read_text().startswith("# a user's town")
    write_routes(town, routes)  # rewriting replaces the block and keeps one generated-by note
    assert town.read_text().count("# Route suites: generated by") == 1
    path = _write(tmp_path / "city-s.yaml", SCENARIO.format(name="city-s", town="city.yaml", density="regular"))
    env = TownEnv(path)
    try:
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=0, options={"route": 0})
        assert info["pedestrians_supported"] is False
        for _ in range(200):
            obs, _, term, trunc, info = env.step(pursuit_action(obs))
            assert np.isfinite(obs["state"]).all()
            if term or trunc:
                break
        assert info["route_completion"] > 0.1
    finally:
        env.close()


def test_routes_command_on_a_bad_town_fails_with_one_line() -> None:
    proc = subprocess.run([sys.executable, "-m", "aco_bench", "routes", "--town", "nope"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: unknown town 'nope'; known towns: town01, town02"
