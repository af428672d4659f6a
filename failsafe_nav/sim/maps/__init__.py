"""Map generators (config group ``map``)."""

from failsafe_nav.sim.maps.base import MapBatch, MapGenerator
from failsafe_nav.sim.maps.clusters import ClustersMap
from failsafe_nav.sim.maps.corridor import CorridorMap
from failsafe_nav.sim.maps.file import FileMap, MapFileError, read_map_file
from failsafe_nav.sim.maps.inlet import InletMap
from failsafe_nav.sim.maps.islands import IslandsMap
from failsafe_nav.sim.maps.mixed import MixedMap
from failsafe_nav.sim.maps.perimeter import PerimeterMap
from failsafe_nav.sim.maps.scatter import ScatterMap
from failsafe_nav.sim.maps.strait import StraitMap

__all__ = [
    "MapBatch",
    "MapGenerator",
    "ClustersMap",
    "CorridorMap",
    "FileMap",
    "MapFileError",
    "read_map_file",
    "MixedMap",
    "PerimeterMap",
    "ScatterMap",
    "StraitMap",
    "InletMap",
    "IslandsMap",
]
