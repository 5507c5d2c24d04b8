"""The elastic strip footing (cases/footing_elastic.toml) against the independent plain-dolfinx
reference of bench/footing_elastic.py at 120 x 80 cells (docs/footing/elastic.json).

Tolerances from the measured numbers (our mesh meshes/footing.geo, h = 0.1 B at the footing):
- flexible centre settlement: ours 5.62934e-4 m, reference 5.62957e-4 m (120 x 80, equal to
  480 x 320 within 1e-6 relative): -0.004 %. Tolerance 0.2 %: 50 x the measured gap, well below
  what a real error shifts (the load edge one of our elements, 0.1 B, off: +9 %; nu 0.25
  instead of 0.3: +5 %).
- rigid rough net bearing pressure: ours 107347 Pa, reference 106727 Pa at 120 x 80 (+0.58 %;
  +0.97 % against the extrapolated reference, the edge singularity converges like h).
  Tolerance 2 %.
"""
import os

from bench.footing_elastic import ROOT, dimensions, ours, reference
from multiscale import fem

REFERENCE_CELLS = 30  # per footing width


def _mesh(tmp_path):
    path = os.path.join(ROOT, "meshes", "footing.msh")
    if os.path.isfile(path):
        return path
    return str(fem.make_msh(os.path.join(ROOT, "meshes", "footing.geo"), tmp_path / "footing.msh"))


def test_flexible_settlement_matches_reference(tmp_path):
    mesh = _mesh(tmp_path)
    mine = ours("flexible", str(tmp_path / "run"), mesh=mesh)
    ref = reference(REFERENCE_CELLS, "flexible", dimensions(mesh))
    assert abs(mine / ref - 1.0) < 2e-3, (mine, ref)


def test_rigid_bearing_pressure_matches_reference(tmp_path):
    mesh = _mesh(tmp_path)
    mine = ours("rigid", str(tmp_path / "run"), mesh=mesh)
    ref = reference(REFERENCE_CELLS, "rigid", dimensions(mesh))
    assert abs(mine / ref - 1.0) < 2e-2, (mine, ref)
