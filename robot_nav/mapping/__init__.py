"""Mapping room: occupancy, explored area, navigable grid and frontiers in the odom frame.

Public surface: `MapperConfig`, `Mapper`, `MapState`, `Frontier` (see `robot_nav.mapping.mapper`), and
`robot_nav.mapping.synthetic` (analytic depth rendering for tests and benchmarks).
"""

from robot_nav.mapping.mapper import Frontier, Mapper, MapperConfig, MapState

__all__ = ["Frontier", "MapState", "Mapper", "MapperConfig"]
