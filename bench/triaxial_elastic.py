"""The linear-elastic triaxial (cases/triaxial_elastic.toml) against its closed forms
(tests/closed_forms.py): smooth platens on the prism of 20-node hexahedra, of 10-node tetrahedra
and on the gmsh cylinder (meshes/cylinder.geo, its default size): the axial stress, the lateral
stress and the volumetric strain of every step against the homogeneous state; rough platens on
the prism at 2 x 2 x 4 and 4 x 4 x 8 and on the cylinder: the apparent modulus of the first step
against its bounds E and M. Run folders go to runs/triaxial_elastic/; writes
docs/triaxial/elastic.json (wall times: this machine, shared with other runs).

    .venv/bin/python -m bench.triaxial_elastic
"""
import csv
import json
import os
import time

import numpy as np

from multiscale import cases, fem, run
from tests.closed_forms import ROOT, moduli, triaxial_smooth

CASE = "cases/triaxial_elastic.toml"
CYLINDER = "meshes/cylinder.msh"
SPECIMENS = {"prism 2x2x4 hexahedra": [], "prism 2x2x4 boxes of 6 tetrahedra": ["problem.cell=tetrahedron"],
             "prism 4x4x8 hexahedra": ["problem.nx=4", "problem.ny=4", "problem.nz=8"],
             "cylinder (meshes/cylinder.geo)": [f"problem.mesh_file={CYLINDER}"]}


def solve(name, platens, overrides):
    case = cases.load(os.path.join(ROOT, CASE), [f"problem.platens={platens}", *overrides])
    out = os.path.join(ROOT, "runs", "triaxial_elastic", platens + "-" + name.split(" (")[0].replace(" ", "_"))
    t = time.time()
    run.run_case(case, out, console=False)
    with open(os.path.join(out, "triaxial.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    rec = {k: np.array([float(r[k]) for r in rows]) for k in ("axial_stress", "lateral_stress", "volumetric_strain")}
    cells = fem.cell_count(run.build_model(case).mesh)
    return case, rec, {"specimen": name, "platens": platens, "cells": cells[0], "gauss_points": cells[0] * cells[1],
                       "wall_s": round(time.time() - t, 2)}


def largest_relative(got, want):
    return float(np.max(np.abs(got - want) / np.abs(want)))


def smooth(name, overrides):
    case, rec, row = solve(name, "smooth", overrides)
    m, p = case.material, case.problem.confining_pressure
    axial, volumetric = triaxial_smooth(len(rec["axial_stress"]), m.young, m.poisson, p, case.loading.increment)
    return dict(row, steps=len(axial), final_axial_stress=float(rec["axial_stress"][-1]),
                closed_form_axial_stress=float(axial[-1]),
                axial_stress_error=largest_relative(rec["axial_stress"], axial),
                lateral_stress_error=largest_relative(rec["lateral_stress"], -p),
                volumetric_strain_error=largest_relative(rec["volumetric_strain"], volumetric))


def rough(name, overrides):
    case, rec, row = solve(name, "rough", [*overrides, "loading.target=0.001"])
    m, p = case.material, case.problem.confining_pressure
    e, oed, _ = moduli(m.young, m.poisson)
    modulus = (rec["axial_stress"][0] + p) / -case.loading.increment
    return dict(row, modulus_over_young=float(modulus / e), oedometric_over_young=float(oed / e),
                lateral_stress_over_p=float(rec["lateral_stress"][0] / -p))


def main():
    if not os.path.isfile(os.path.join(ROOT, CYLINDER)):
        fem.make_msh(os.path.join(ROOT, "meshes", "cylinder.geo"), os.path.join(ROOT, CYLINDER))
    os.chdir(ROOT)  # the case's relative mesh path
    out = {"command": ".venv/bin/python -m bench.triaxial_elastic (from the repository root)", "case": CASE,
           "dolfinx": ".".join(map(str, fem.DOLFINX_VERSION)),
           "errors": "the largest relative difference over the steps from the closed form",
           "smooth": [smooth(n, o) for n, o in SPECIMENS.items()],
           "rough": [rough(n, o) for n, o in SPECIMENS.items() if "tetrahedra" not in n]}
    path = os.path.join(ROOT, "docs", "triaxial", "elastic.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(path)


if __name__ == "__main__":
    main()
