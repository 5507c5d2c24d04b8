"""Lame's thick-walled sphere (tests/closed_forms.py) at a series of element sizes, in 10-node
tetrahedra on the curved geometry and in P2 on straight-sided 4-node cells: the relative L2
displacement errors, their successive and fitted orders, and the wall time of each solve (this
machine, shared with other runs). Writes docs/triaxial/lame_sphere.json.

    .venv/bin/python -m bench.lame_sphere
"""
import json
import os
import tempfile
import time

from multiscale import fem
from tests.closed_forms import A, B, E, NU, P, ROOT, fitted_rate, rates, shell_error

SIZES = (0.5, 0.35, 0.25, 0.18, 0.125)


def series(directory, order):
    rows = []
    for h in SIZES:
        t = time.time()
        row = shell_error(directory, h, order)
        rows.append(dict(row, wall_s=round(time.time() - t, 2)))
        print(f"order {order} h {h}: {row['cells']} cells, error {row['error']:.3e}", flush=True)
    return {"rows": rows, "successive_rates": rates(rows), "fitted_rate": fitted_rate(rows)}


def main():
    out = {"command": ".venv/bin/python -m bench.lame_sphere (from the repository root)",
           "mesh": "meshes/sphere_shell.geo", "dolfinx": ".".join(map(str, fem.DOLFINX_VERSION)),
           "young": E, "poisson": NU, "inner_pressure": P, "inner_radius": A, "outer_radius": B,
           "error": "||u_h - u||_L2 / ||u||_L2 over the mesh, u interpolated in P4",
           "size": "(volume / cells)^(1/3)"}
    with tempfile.TemporaryDirectory() as tmp:
        out["curved_10_node"] = series(tmp, 2)
        out["straight_4_node_geometry"] = series(tmp, 1)
    path = os.path.join(ROOT, "docs", "triaxial", "lame_sphere.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(path)


if __name__ == "__main__":
    main()
