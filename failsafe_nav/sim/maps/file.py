"""A fixed map read from a YAML file: the same landmarks for every env."""

from __future__ import annotations

import importlib.resources
import math
from pathlib import Path

import torch
import yaml

from failsafe_nav.arguments import ConfigError
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator


class MapFileError(ConfigError):
    """A map file that cannot be used; the message names the file and the problem."""

    label = "map file error"  # what the one-line report starts with (not a config error)


def _numbers(path: Path, name: str, value, length: int | None = None) -> list[float]:
    if not isinstance(value, (list, tuple)) or (length is not None and len(value) != length):
        expected = f"a list of {length} numbers" if length else "a list of numbers"
        raise MapFileError(f"{path}: '{name}' must be {expected}, got {value!r}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise MapFileError(f"{path}: '{name}' must hold finite numbers, got {item!r}")
        out.append(float(item))
    return out


EXAMPLE_MAPS = "failsafe_nav/maps"  # pkg:// form of the shipped example maps
PACKAGE_URL = "pkg://"


def resolve_map_path(path: str | Path) -> Path:
    """The file that ``map.path`` names, in one of three forms:

    - a file path (relative to the working directory),
    - ``pkg://PACKAGE/RELATIVE/PATH``: a file inside an installed package, e.g.
      ``pkg://failsafe_nav/maps/bay.yaml`` (or a map shipped in your own package),
    - the bare name of a shipped example map (``bay``, ``crossing``, ``open_field``).
    """
    text = str(path)
    if text.startswith(PACKAGE_URL):
        package, _, relative = text[len(PACKAGE_URL) :].partition("/")
        try:
            root = importlib.resources.files(package)
        except ModuleNotFoundError:
            raise MapFileError(f"map file {text}: package {package!r} is not installed") from None
        return Path(str(root.joinpath(relative)))
    candidate = Path(text).expanduser()
    if candidate.exists() or candidate.suffix or "/" in text:
        return candidate
    return resolve_map_path(f"{PACKAGE_URL}{EXAMPLE_MAPS}/{text}.yaml")


def example_map_names() -> list[str]:
    folder = resolve_map_path(f"{PACKAGE_URL}{EXAMPLE_MAPS}")
    return sorted(p.stem for p in folder.glob("*.yaml"))


def read_map_file(path: str | Path, sensor_range: float = 5.0) -> dict:
    """Parse and check a map file; return ``landmarks`` (L, 2), ``start`` (3,) or None, ``goal`` (2,)
    or None, ``bounds`` (4,).

    Format: ``landmarks: [[x, y], ...]`` (m), optional ``start: [x, y, heading]`` (m, m, rad),
    optional ``goal: [x, y]``, optional ``bounds: [xmin, ymin, xmax, ymax]`` (default: bounding
    box of landmarks, start and goal grown by ``sensor_range``).
    """
    named = str(path)
    path = resolve_map_path(path)
    if not path.is_file():
        if "/" not in named and not Path(named).suffix:
            raise MapFileError(
                f"map file {named} does not exist: not a file, and the example maps are {example_map_names()}"
            )
        raise MapFileError(f"map file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise MapFileError(f"{path}: not valid YAML ({err})") from None
    if not isinstance(data, dict):
        raise MapFileError(f"{path}: expected a mapping with a 'landmarks' list")
    unknown = set(data) - {"landmarks", "start", "goal", "bounds"}
    if unknown:
        raise MapFileError(f"{path}: unknown fields {sorted(unknown)}; allowed: landmarks, start, goal, bounds")
    if "landmarks" not in data:
        raise MapFileError(f"{path}: missing field 'landmarks'")
    raw = data["landmarks"]
    if not isinstance(raw, list) or not raw:
        raise MapFileError(f"{path}: 'landmarks' must be a non-empty list of [x, y]")
    landmarks = torch.tensor([_numbers(path, f"landmarks[{i}]", p, 2) for i, p in enumerate(raw)])
    start = torch.tensor(_numbers(path, "start", data["start"], 3)) if "start" in data else None
    goal = torch.tensor(_numbers(path, "goal", data["goal"], 2)) if "goal" in data else None
    points = [landmarks] + [p[None, :2] for p in (start, goal) if p is not None]
    every = torch.cat(points)
    if "bounds" in data:
        bounds = torch.tensor(_numbers(path, "bounds", data["bounds"], 4))
        if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
            raise MapFileError(
                f"{path}: 'bounds' must be [xmin, ymin, xmax, ymax] with min < max, got {bounds.tolist()}"
            )
    else:
        bounds = torch.cat([every.amin(0) - sensor_range, every.amax(0) + sensor_range])
    return {"landmarks": landmarks, "start": start, "goal": goal, "bounds": bounds}


class FileMap(MapGenerator):
    """The landmarks (and optional start pose and goal) of the YAML file at ``path``.

    Starts and goals the file leaves out are sampled per episode like any other map.
    """

    def __init__(self, path: str, sensor_range: float = 5.0, landmark_radius: float = 1.0):
        if not path:
            raise MapFileError("map=file needs map.path=/path/to/map.yaml")
        content = read_map_file(path, sensor_range)
        self.path = path
        self.landmarks, self.start, self.goal, self.bounds = (
            content["landmarks"],
            content["start"],
            content["goal"],
            content["bounds"],
        )
        self.max_landmarks = self.landmarks.shape[0]
        for name, point in (("start", self.start), ("goal", self.goal)):
            if point is None:
                continue
            gap = torch.linalg.vector_norm(self.landmarks - point[:2], dim=-1).min().item()
            if gap < landmark_radius:
                raise MapFileError(
                    f"{path}: {name} {[float(f'{v:.6g}') for v in point[:2].tolist()]} is inside an obstacle "
                    f"({gap:.2f} m from a landmark, radius {landmark_radius} m)"
                )

    def generate(self, n, generator, device):
        batch = MapBatch.without_endpoints(
            self.landmarks.to(device).expand(n, -1, -1).clone(),
            torch.ones(n, self.max_landmarks, dtype=torch.bool, device=device),
            self.bounds.to(device).expand(n, 4).clone(),
        )
        if self.start is not None:
            batch.start = self.start.to(device).expand(n, 3).clone()
            batch.has_start[:] = True
        if self.goal is not None:
            batch.goal = self.goal.to(device).expand(n, 2).clone()
            batch.has_goal[:] = True
        return batch

    @classmethod
    def check_option(cls, node, cfg, key: str) -> None:
        if not node.path:
            raise ConfigError(f"{key}.path is empty: map=file needs {key}.path=/path/to/map.yaml")
