"""The triaxial problem (multiscale/problems/triaxial.py) with the linear-elastic material against
its closed forms: smooth platens give the homogeneous state step by step on the updated geometry
(prism of 20-node hexahedra, of 10-node tetrahedra, the gmsh cylinder of hexahedra); rough platens stiffen the
platen force within the bounds of the uniaxial and the oedometric modulus; the run writes
triaxial.csv; bad input is a one-line error naming the key."""
import csv
import os

import numpy as np
import pytest

from closed_forms import moduli, triaxial_smooth
from conftest import ROOT
from multiscale import cases, fem, problems, run, solver
from multiscale.cases import CaseError

CASE = os.path.join(ROOT, "cases", "triaxial_elastic.toml")
E, NU, P0 = 1e8, 0.3, 1e5  # the case file's material and confining pressure
H = 1e-3  # its axial strain increment
SETTINGS = solver.NewtonSettings(residual_rtol=1e-10, displacement_rtol=1e-10, max_iterations=8)


def build(*overrides):
    case = cases.load(CASE, list(overrides))
    assert (case.material.young, case.material.poisson, case.problem.confining_pressure, case.loading.increment) \
        == (E, NU, P0, H)
    return run.build_problem(case)


def solve(problem, model, steps):
    material = run.build_material(cases.load(CASE), problem, model.n_points, model.strain_size)
    return solver.run(problem, model, material, SETTINGS, H, n_steps=steps), material


def homogeneous(steps):
    return triaxial_smooth(steps, E, NU, P0, H)


def cylinder(tmp_path, n=2):
    """meshes/cylinder.geo meshed into tmp_path, coarse: 3 n^2 hexahedra a layer (n^2 in the core,
    4 n n/2 in the ring), 2 n layers."""
    return str(fem.make_msh(os.path.join(ROOT, "meshes", "cylinder.geo"), tmp_path / f"cylinder_{n}.msh",
                            {"n": n, "m": n // 2, "layers": 2 * n}))


def check_homogeneous(problem, model, steps=3):
    state, material = solve(problem, model, steps)
    axial, volumetric = homogeneous(steps)
    rec = state.records
    np.testing.assert_allclose([r["axial_stress"] for r in rec], axial, rtol=1e-9)
    np.testing.assert_allclose([r["lateral_stress"] for r in rec], -P0, rtol=1e-9)
    np.testing.assert_allclose([r["volumetric_strain"] for r in rec], volumetric, rtol=1e-8)
    s = material.stress  # every Gauss point: (-p, -p, sigma_z, 0, 0, 0)
    np.testing.assert_allclose(s[:, :3], np.tile([-P0, -P0, axial[-1]], (model.n_points, 1)), rtol=1e-8)
    np.testing.assert_allclose(s[:, 3:], 0.0, atol=1e-7 * P0)


@pytest.mark.parametrize("cell, per_cell", [("hexahedron", 8), ("tetrahedron", 4)])
def test_smooth_prism_is_homogeneous(cell, per_cell):
    problem, model = build(f"problem.cell={cell}")
    boxes = 2 * 2 * 4
    assert (model.dim, model.strain_size, model.n_qp) == (3, 6, per_cell)
    assert model.n_cells == boxes * (1 if cell == "hexahedron" else 6)
    assert problem.planned_cells() == (model.n_cells, per_cell)
    check_homogeneous(problem, model)


def test_smooth_cylinder_is_homogeneous(tmp_path):
    problem, model = build(f"problem.mesh_file={cylinder(tmp_path)}")
    assert fem.cell_name(model.mesh) == "hexahedron" and set(model.tagged.names) == {"bottom", "top", "lateral"}
    assert model.n_cells == 3 * 2 ** 2 * 4
    # the reference volume is the faceted cylinder's (straight-sided cells inside the circle)
    assert problem.initial_volume == pytest.approx(fem.volume(model.mesh), rel=1e-14)
    assert 0.85 < problem.initial_volume / (np.pi * 0.025 ** 2 * 0.1) < 1
    check_homogeneous(problem, model, steps=2)


def platen_modulus(*overrides):
    """The first step's axial-stress increment over its strain, E for smooth platens."""
    problem, model = build(*overrides)
    state, _ = solve(problem, model, 1)
    return (state.records[0]["axial_stress"] + P0) / -H


@pytest.mark.parametrize("mesh", [(), ("problem.nx=4", "problem.ny=4", "problem.nz=8")])
def test_rough_platens_stiffen_within_the_elastic_bounds(mesh):
    """Platens held in x and y confine the specimen's ends: the apparent modulus lies above E (free
    ends) and below the oedometric M = E (1 - nu) / ((1 + nu) (1 - 2 nu)) (every section held). For
    the height of twice the width: measured 1.0375 E on 2 x 2 x 4 cells, 1.0337 E on 4 x 4 x 8 (the
    end effect, resolved better on the finer mesh); the bounds below hold each within 1.5 % of E."""
    modulus = platen_modulus("problem.platens=rough", *mesh)
    oedometric = moduli(E, NU)[1]
    assert E < modulus < oedometric
    assert 1.02 * E < modulus < 1.05 * E, modulus / E


def test_rough_cylinder_runs_and_writes_its_record(tmp_path):
    mesh = cylinder(tmp_path)
    case = cases.load(CASE, ["problem.platens=rough", f"problem.mesh_file={mesh}", "loading.target=0.002",
                             "output.fields_every=1", "output.checkpoint_every=0"])
    out = str(tmp_path / "run")
    run.run_case(case, out, console=False)
    with open(os.path.join(out, "triaxial.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and list(rows[0])[:5] == ["step", "axial_strain", "axial_stress", "lateral_stress",
                                                    "volumetric_strain"]
    axial = [float(r["axial_stress"]) for r in rows]
    # above the smooth cylinder's -p - E e, below the oedometric bound
    smooth = homogeneous(2)[0]
    _, m, lam = moduli(E, NU)
    oedometric = -P0 - m * H * np.arange(1, 3)
    assert all(o < a < s for o, a, s in zip(oedometric, axial, smooth)), axial
    # the held ends press sideways: the mean lateral stress lies between the free sides' -p and the
    # held section's -p + lambda e_z (measured -1.048 p and -1.095 p on these 48 cells)
    lateral = [float(r["lateral_stress"]) for r in rows]
    assert all(-P0 - lam * H * k < s < -P0 for k, s in zip((1, 2), lateral)), lateral
    assert os.path.isfile(os.path.join(out, "fields.xdmf"))


def test_bad_input_names_the_key(tmp_path):
    with pytest.raises(CaseError, match=r"^problem.nx and problem.ny must be even with smooth platens .* "
                                        r"got nx = 2, ny = 3$"):
        cases.load(CASE, ["problem.ny=3"])
    cases.load(CASE, ["problem.ny=3", "problem.platens=rough"])  # rough platens need no centre vertex
    with pytest.raises(CaseError, match="^problem.cell must be one of 'hexahedron', 'tetrahedron', got 'prism'"):
        cases.load(CASE, ["problem.cell=prism"])
    with pytest.raises(CaseError, match="^problem.platens must be one of 'smooth', 'rough'"):
        cases.load(CASE, ["problem.platens=glued"])
    with pytest.raises(CaseError, match="^problem.mesh_file: file not found: .*nowhere.msh"):
        build(f"problem.mesh_file={tmp_path / 'nowhere.msh'}")
    annulus = str(fem.make_msh(os.path.join(ROOT, "meshes", "annulus.geo"), tmp_path / "annulus.msh"))
    with pytest.raises(CaseError, match=f"^problem: {annulus}: a 2D mesh, where a 3D one is needed$"):
        build(f"problem.mesh_file={annulus}")
    cylinder_msh = cylinder(tmp_path)
    with pytest.raises(CaseError, match=f"^problem: {cylinder_msh}: a 3D mesh, where a 2D one is needed$"):
        run.build_problem(cases.from_dict({"problem": {"type": "biaxial", "mesh_file": cylinder_msh},
                                           "material": {"type": "linear_elastic"}}))
    shell = str(fem.make_msh(os.path.join(ROOT, "meshes", "sphere_shell.geo"), tmp_path / "shell.msh", {"h": 0.5}))
    with pytest.raises(CaseError, match=f"^problem: {shell}: no boundary named bottom, lateral, top "):
        build(f"problem.mesh_file={shell}", "problem.platens=rough")
    with pytest.raises(CaseError, match=r"^problem: smooth platens need a mesh vertex at the bottom centre, "
                                        r"\(0, 0, 0\)"):
        build(f"problem.mesh_file={cylinder(tmp_path, n=3)}")  # odd: no vertex at the centre


def test_a_2d_packing_for_the_3d_model_is_refused(rve60):
    """The RVE material's dimension must be the model's: real YADE workers on a 2D packing."""
    packing = rve60
    case = cases.load(CASE, ["problem.nx=2", "problem.ny=2", "problem.nz=1", "material.type=rve",
                             f"material.packing={packing}", "material.workers=1"])
    problem, model = run.build_problem(case)
    with pytest.raises(CaseError, match=r"^material.packing: 2D packings \(strain size 3\) for a model of "
                                        r"strain size 6$"):
        run.build_material(case, problem, model.n_points, model.strain_size)


@pytest.mark.parametrize("name, rves", [("triaxial_rough", 128), ("triaxial_rough_8192", 8192)])
def test_the_rve_cases_are_valid_and_of_their_size(name, rves):
    """The reduced and the original's case files: rough platens, 100 kPa, 100 steps of 0.1 %, one RVE
    of the 3D packing per Gauss point of the 20-node hexahedra."""
    case = cases.load(os.path.join(ROOT, "cases", f"{name}.toml"))
    p = case.problem
    assert (p.type, p.platens, p.cell, p.confining_pressure) == ("triaxial", "rough", "hexahedron", 1e5)
    assert (p.width, p.depth, p.height) == (0.05, 0.05, 0.1)
    assert (case.loading.increment, case.loading.target) == (1e-3, 0.1)
    assert case.material.type == "rve" and case.material.packing.endswith("rve/rve3d_1000.yade.bin")
    cells, per_cell = problems.build(p).planned_cells()
    assert (cells * per_cell, cells) == (rves, rves // 8)
