"""The unload-reload path of one RVE (tests/test_loose_points.py, bench/loose_point.py): the 100-disk
packing strained isotropically in steps of 5e-4 per component to an extension of 8e-3 (it loses its
last contact near 5e-3), then compressed back to -2e-3; through the driver (an RveMaterial of one
point on one real worker, each step evaluated and committed) and straight from the DEM in this
process (yade_scripts.rves.RveSet): the same steps, so the same bits."""
import os

import numpy as np

from tests.conftest import ROOT

PACKING = os.path.join(ROOT, "rve", "rve_100.yade.bin")
STEP = 5e-4
PATH = [STEP] * 16 + [-STEP] * 20  # the xx and yy strain increment of each step
STEPPING = dict(dem_steps_per_strain=1e5, max_unbalanced=0.02, max_relax_steps=1000)  # the case defaults
FRACTION, STIFFNESS = 0.01, 0.01  # material.loose_pressure, loose_stiffness (their defaults)


def increments():
    return [np.array([[d, d, 0.0]]) for d in PATH]


def driver_path():
    """((initial stress, initial tangent), rows): per step the stress, tangent, loose flag of the trial
    and of the committed state's micro_state, contacts and the commit's log words, through the driver."""
    from tests.rve_options import checked_rve_material
    rows = []
    with checked_rve_material(PACKING, 1, workers=1, loose_pressure=FRACTION, loose_stiffness=STIFFNESS,
                              **STEPPING) as m:
        initial = (m.stress[0].copy(), m.initial_tangent[0].copy())
        for de in increments():
            s, t = m.evaluate(de)
            contacts, trial_loose = int(m.diagnostics["contacts"][0]), bool(m.diagnostics["loose"][0])
            m.commit()
            rows.append(dict(stress=s[0], tangent=t[0], loose=trial_loose, contacts=contacts,
                             micro_loose=bool(m.micro_state()["loose"][0]), note=m.loose_note))
    return initial, rows


def direct_path():
    """(initial stress, rows): per step the stress, the Kruyt-Rothenburg tangent, the contacts and
    the largest disk speed about the cell's affine field (YADE's state.vel in a periodic cell)
    straight from the DEM kernel (YADE in this process: run it in a fresh one)."""
    from yade_scripts.dem import O
    from yade_scripts.rves import RveSet, Stepping
    rves = RveSet()
    load = rves.load([PACKING], Stepping(k=STEPPING["dem_steps_per_strain"], max_unbalanced=STEPPING["max_unbalanced"],
                                         max_relax=STEPPING["max_relax_steps"]))
    rows = []
    for de in increments():
        _, o, _ = rves.trial(de)
        speed = max(np.hypot(b.state.vel[0], b.state.vel[1]) for b in O.bodies)
        rows.append(dict(stress=o["stress"][0].copy(), tangent=o["tangent"][0].copy(), contacts=int(o["contacts"][0]),
                         unbalanced=float(o["unbalanced"][0]), dem_steps=int(o["dem_steps"][0]),
                         max_speed=float(speed), dt=float(O.dt)))
    return load["stress"][0], rows
