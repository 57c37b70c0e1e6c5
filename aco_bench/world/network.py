"""SUMO road networks: build them with ``netgenerate`` (cached by parameter hash) or read a user's
``.net.xml``, and expose their geometry (read with sumolib, never parsed by hand).

:class:`TownNetwork` is the one object that knows a town's geometry: lanes, junctions, traffic
lights, and a rasterised drivable-area map used by the infraction checks.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import sumolib

from aco_bench.errors import ConfigError, SimulatorError
from aco_bench.paths import cache_root
from aco_bench.utils.io import atomic_path, content_hash
from aco_bench.world.scenario import GeneratedNetwork, TownSpec

#: Version of the generation recipe below; bump it when the netgenerate call changes.
_RECIPE = 3
RASTER_RES = 0.2  # [m] cell size of the drivable-area map


def sumo_binary(name: str) -> str:
    """Path of a SUMO binary (``sumo``, ``netgenerate``), or a SimulatorError saying how to get it."""
    home = os.environ.get("SUMO_HOME")
    candidates = [Path(home) / "bin" / name] if home else []
    try:
        import sumo  # the eclipse-sumo wheel

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / name)
    except ImportError:
        pass
    for cand in candidates:
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand)
    found = shutil.which(name)
    if found:
        return found
    raise SimulatorError(
        f"SUMO binary '{name}' not found (looked in $SUMO_HOME/bin, the eclipse-sumo package and PATH); "
        "install it with: pip install eclipse-sumo==1.28.0"
    )


def _netgenerate_args(gen: GeneratedNetwork) -> list[str]:
    lay = gen.layout
    if lay.kind == "grid":
        args = ["--grid", f"--grid.x-number={lay.x_number}", f"--grid.y-number={lay.y_number}",
                f"--grid.length={lay.length}", "--grid.attach-length=0"]
    elif lay.kind == "spider":
        args = ["--spider", f"--spider.arm-number={lay.arms}", f"--spider.circle-number={lay.circles}",
                f"--spider.space-radius={lay.radius}"]
        if lay.omit_center:
            args.append("--spider.omit-center")
    else:
        args = ["--rand", f"--rand.iterations={lay.iterations}", f"--rand.min-distance={lay.min_distance}",
                f"--rand.max-distance={lay.max_distance}", f"--seed={lay.seed}"]
        if lay.grid:
            args.append("--rand.grid")
    args += [f"--default.lanenumber={gen.lanes_per_direction}", f"--default.speed={gen.speed_limit}",
             "--default-junction-type=priority", "--no-turnarounds",
             f"--default.junctions.radius={gen.junction_radius}", f"--tls.cycle.time={gen.tls_cycle_s:g}",
             "--no-warnings"]
    if gen.sidewalks:
        args.append("--sidewalks.guess")
    if gen.crossings:
        args.append("--crossings.guess")
    return args


def _run_netgenerate(args: list[str], out: Path) -> None:
    cmd = [sumo_binary("netgenerate"), *args, f"--output-file={out}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or not out.is_file():
        raise SimulatorError(f"netgenerate failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")


def four_way_junctions(net: sumolib.net.Net) -> list[str]:
    """Ids of junctions with four or more incoming vehicle roads."""
    out = []
    for node in net.getNodes():
        incoming = [e for e in node.getIncoming() if e.getFunction() == "" and e.allows("passenger")]
        if len(incoming) >= 4:
            out.append(node.getID())
    return sorted(out)


def generated_network_path(gen: GeneratedNetwork, cache_dir: Path | None = None) -> Path:
    """Build (or reuse) the network for ``gen``: ``<cache>/networks/<hash>.net.xml``.

    Traffic lights at four-way junctions need two passes: the first finds the junctions, the
    second sets them with ``--tls.set``. Both outputs are written atomically.
    """
    key = content_hash({"recipe": _RECIPE, "sumo": sumolib.__version__ if hasattr(sumolib, "__version__") else "",
                        "gen": gen.model_dump(mode="json")})
    folder = (cache_dir or cache_root()) / "networks"
    final = folder / f"{key}.net.xml"
    if final.is_file():
        return final
    args = _netgenerate_args(gen)
    with atomic_path(final) as tmp:
        _run_netgenerate(args, tmp)
        if gen.traffic_lights == "four_way":
            tls = four_way_junctions(sumolib.net.readNet(str(tmp)))
            if tls:
                _run_netgenerate([*args, f"--tls.set={','.join(tls)}"], tmp)
    return final


def town_network_path(town: TownSpec, town_dir: Path, cache_dir: Path | None = None) -> Path:
    """The ``.net.xml`` of a town: generated and cached, or the user's file (checked to exist)."""
    if town.generate is not None:
        return generated_network_path(town.generate, cache_dir)
    assert town.net_file is not None
    path = Path(town.net_file)
    if not path.is_absolute():
        path = town_dir / path
    if not path.is_file():
        raise ConfigError(f"town '{town.name}': net_file not found: {path}")
    return path


@dataclass(frozen=True)
class LaneGeom:
    """A lane's centre line. ``shape``: (N, 2) float array [m]; ``width`` [m]."""

    lane_id: str
    edge_id: str
    shape: np.ndarray
    width: float
    internal: bool
    vehicles: bool  # passenger cars allowed
    pedestrians_only: bool  # sidewalk or crossing


class TownNetwork:
    """A SUMO network's geometry, read with sumolib, plus derived maps.

    Coordinates are SUMO's network coordinates in metres (x east, y north).
    """

    def __init__(self, net_file: str | os.PathLike[str]):
        self.net_file = Path(net_file)
        if not self.net_file.is_file():
            raise ConfigError(f"network file not found: {self.net_file}")
        try:
            self.net = sumolib.net.readNet(str(self.net_file), withInternal=True, withPedestrianConnections=True)
        except Exception as exc:  # sumolib raises xml.sax errors, KeyErrors, ... on bad files
            raise ConfigError(f"{self.net_file}: not a readable SUMO network: {exc}") from exc
        if not self.vehicle_edges():
            raise ConfigError(f"{self.net_file}: the network has no road that passenger cars may use")
        xmin, ymin, xmax, ymax = self.net.getBoundary()
        margin = 30.0
        self.origin = (xmin - margin, ymin - margin)  # [m] raster cell (0, 0)
        self.raster_shape = (int(math.ceil((ymax - ymin + 2 * margin) / RASTER_RES)),
                             int(math.ceil((xmax - xmin + 2 * margin) / RASTER_RES)))

    # ------------------------------------------------------------------ lanes and edges
    def vehicle_edges(self) -> list[sumolib.net.edge.Edge]:
        """Normal (non-internal) edges with at least one lane for passenger cars."""
        return [e for e in self.net.getEdges(withInternal=False)
                if e.getFunction() == "" and any(l.allows("passenger") for l in e.getLanes())]

    @cached_property
    def lanes(self) -> list[LaneGeom]:
        """Every lane of the network (internal junction lanes included)."""
        out = []
        for edge in self.net.getEdges(withInternal=True):
            func = edge.getFunction()
            if func == "walkingarea":
                continue
            for lane in edge.getLanes():
                shape = np.asarray(lane.getShape(), dtype=np.float64)
                if len(shape) < 2:
                    continue
                veh = lane.allows("passenger")
                ped_only = (not veh) and lane.allows("pedestrian")
                out.append(LaneGeom(lane.getID(), edge.getID(), shape, float(lane.getWidth()),
                                    func == "internal", veh, ped_only or func == "crossing"))
        return out

    def lane_shape(self, lane_id: str) -> np.ndarray:
        return np.asarray(self.net.getLane(lane_id).getShape(), dtype=np.float64)

    # ------------------------------------------------------------------ raster maps
    def to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the raster cell containing (x, y); may be outside the raster."""
        # Same rounding as the painting in _px: a cell covers its centre +- RASTER_RES / 2.
        return (int(math.floor((y - self.origin[1]) / RASTER_RES + 0.5)),
                int(math.floor((x - self.origin[0]) / RASTER_RES + 0.5)))

    def _px(self, pts: np.ndarray) -> np.ndarray:
        return np.round((pts - np.asarray(self.origin)) / RASTER_RES).astype(np.int32)

    @cached_property
    def drivable(self) -> np.ndarray:
        """(rows, cols) bool: True where a car may be (vehicle lanes and junction areas)."""
        img = np.zeros(self.raster_shape, np.uint8)
        for lane in self.lanes:
            if lane.vehicles:
                thick = max(1, int(round(lane.width / RASTER_RES)))
                cv2.polylines(img, [self._px(lane.shape)], False, 1, thickness=thick)
        for node in self.net.getNodes():
            shape = node.getShape()
            if len(shape) >= 3 and any(e.allows("passenger") for e in node.getIncoming()):
                cv2.fillPoly(img, [self._px(np.asarray(shape)[:, :2])], 1)
        return img.astype(bool)

    @cached_property
    def lane_heading(self) -> np.ndarray:
        """(rows, cols) float32: driving direction [rad, math convention] of the normal vehicle lane
        covering each cell; NaN on junctions, sidewalks and off-road."""
        img = np.full(self.raster_shape, np.nan, np.float32)
        for lane in self.lanes:
            if not lane.vehicles or lane.internal:
                continue
            thick = max(1, int(round(lane.width / RASTER_RES)))
            px = self._px(lane.shape)
            for (a, b), (pa, pb) in zip(zip(lane.shape[:-1], lane.shape[1:]), zip(px[:-1], px[1:])):
                heading = math.atan2(b[1] - a[1], b[0] - a[0])
                cv2.line(img, tuple(int(v) for v in pa), tuple(int(v) for v in pb), float(heading), thickness=thick)
        # Junction areas are not judged for direction.
        mask = np.zeros(self.raster_shape, np.uint8)
        for node in self.net.getNodes():
            shape = node.getShape()
            if len(shape) >= 3:
                cv2.fillPoly(mask, [self._px(np.asarray(shape)[:, :2])], 1)
        img[mask.astype(bool)] = np.nan
        return img

    def is_drivable(self, x: float, y: float) -> bool:
        r, c = self.to_cell(x, y)
        if 0 <= r < self.raster_shape[0] and 0 <= c < self.raster_shape[1]:
            return bool(self.drivable[r, c])
        return False

    def heading_at(self, x: float, y: float) -> float:
        """Lane direction [rad] at (x, y), or NaN where none is defined."""
        r, c = self.to_cell(x, y)
        if 0 <= r < self.raster_shape[0] and 0 <= c < self.raster_shape[1]:
            return float(self.lane_heading[r, c])
        return math.nan

    # ------------------------------------------------------------------ traffic lights
    def traffic_light_ids(self) -> list[str]:
        return [t.getID() for t in self.net.getTrafficLights()]
