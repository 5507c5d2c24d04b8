"""multiscale: hierarchical FEM x DEM simulation of granular soils."""

__version__ = "0.1.0"
