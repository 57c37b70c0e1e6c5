"""Weather presets: registry, splits, validation."""

from __future__ import annotations

import math

import pytest

from aco_bench.errors import ConfigError, UnknownNameError
from aco_bench.world.weather import WeatherSpec, load_weather, weather_files, weathers_for_split

TRAIN = ["clear-noon", "clear-sunset", "hard-rain-noon", "wet-noon"]
TEST = ["soft-rain-sunset", "wet-cloudy-sunset"]


def test_splits_are_carla_like_and_sorted():
    assert weathers_for_split("train") == TRAIN
    assert weathers_for_split("test") == TEST
    assert not set(TRAIN) & set(TEST)


@pytest.mark.parametrize("name", TRAIN + TEST)
def test_every_preset_loads_and_is_named_after_its_file(name):
    spec = load_weather(name)
    assert spec.name == name
    assert spec.split == ("train" if name in TRAIN else "test")
    assert math.isclose(sum(v * v for v in spec.light_direction), 1.0, rel_tol=1e-9)


def test_every_registered_file_is_a_preset():
    assert sorted(weather_files()) == sorted(TRAIN + TEST)


def test_unknown_weather_lists_the_known_ones():
    with pytest.raises(UnknownNameError) as err:
        load_weather("foggy-midnight")
    message = str(err.value)
    assert "foggy-midnight" in message
    for name in TRAIN + TEST:
        assert name in message


def test_unknown_split_is_a_config_error():
    with pytest.raises(ConfigError, match="split"):
        weathers_for_split("validation")


def test_bad_field_names_file_and_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nsplit: train\nfog_density: 5.0\nsunshine: 1\n")
    with pytest.raises(ConfigError) as err:
        load_weather(str(bad))
    message = str(err.value)
    assert str(bad) in message and "fog_density" in message and "sunshine" in message


def test_name_must_match_file(tmp_path):
    other = tmp_path / "mine.yaml"
    other.write_text("name: theirs\nsplit: test\n")
    with pytest.raises(ConfigError, match="must match the file name"):
        load_weather(str(other))


def test_presets_are_distinct():
    specs = [load_weather(n).model_dump(exclude={"name", "description", "split"}) for n in TRAIN + TEST]
    assert len({repr(sorted(s.items())) for s in specs}) == len(specs)


def test_spec_is_frozen():
    spec = WeatherSpec(name="x", split="train")
    with pytest.raises(Exception):
        spec.rain = 1.0  # type: ignore[misc]
