"""One RVE unloaded isotropically past zero mean stress and reloaded (docs/loose.md): the stress
path through the driver (an RveMaterial of one point on a real worker, material.loose_pressure and
loose_stiffness at their defaults) against a direct DEM run of the same steps in this process
(tests/loose_path.py holds both; tests/test_loose_points.py checks them).

Writes docs/loose/unload_reload.csv (one row per step), unload_reload.json (the headline numbers)
and unload_reload.png.

    .venv/bin/python -m bench.loose_point
"""
import os

# one thread before numpy loads, as a worker starts (and as tests/conftest.py's in_fresh_process
# runs the test): the direct run hosts YADE scenes in this process
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
import multiscale  # noqa: E402,F401  isort: skip  (before numpy: it pins OpenBLAS's kernels)

import csv  # noqa: E402
import json  # noqa: E402

import numpy as np  # noqa: E402

from multiscale.plots import plt  # noqa: E402
from multiscale.tensors import mean_and_deviatoric  # noqa: E402
from tests.loose_path import FRACTION, PACKING, PATH, ROOT, STEPPING, STIFFNESS, direct_path, driver_path  # noqa: E402

OUT = os.path.join(ROOT, "docs", "loose")
COLUMNS = ("step", "strain_xx", "volumetric_strain", "p_driver", "q_driver", "p_direct", "q_direct", "contacts",
           "unbalanced_direct", "loose", "dem_steps", "max_speed", "tangent_xx_driver", "tangent_xx_direct")


def rows_of(initial, driver, s0_direct, direct):
    """The CSV rows, step 0 the packing as loaded."""
    (s0, d0) = initial
    (p0, q0), (p0d, q0d) = mean_and_deviatoric(s0), mean_and_deviatoric(s0_direct)
    rows = [dict(step=0, strain_xx=0.0, volumetric_strain=0.0, p_driver=-p0, q_driver=q0, p_direct=-p0d, q_direct=q0d,
                 contacts="", unbalanced_direct="", loose=0, dem_steps=0, max_speed="", tangent_xx_driver=d0[0, 0],
                 tangent_xx_direct=d0[0, 0])]
    strain = 0.0
    for i, (d, r, o) in enumerate(zip(PATH, driver, direct), start=1):
        strain += d
        (p, q), (pd, qd) = mean_and_deviatoric(r["stress"]), mean_and_deviatoric(o["stress"])
        # + 0.0: a stress-free packing's mean stress is -0.0
        rows.append(dict(step=i, strain_xx=strain, volumetric_strain=2 * strain, p_driver=-p + 0.0, q_driver=q,
                         p_direct=-pd + 0.0, q_direct=qd, contacts=o["contacts"], unbalanced_direct=o["unbalanced"],
                         loose=int(r["loose"]), dem_steps=o["dem_steps"], max_speed=o["max_speed"],
                         tangent_xx_driver=r["tangent"][0, 0], tangent_xx_direct=o["tangent"][0, 0]))
    return rows


def headline(rows, dt):
    """The numbers docs/loose.md quotes, from the rows."""
    body = rows[1:]
    free = [r for r in body if r["contacts"] == 0]
    loose = [r for r in body if r["loose"]]
    after = [r for r in body if r["step"] > loose[-1]["step"]]
    speed = max(r["max_speed"] for r in free)
    return {
        "command": ".venv/bin/python -m bench.loose_point (from the repository root)",
        "packing": os.path.relpath(PACKING, ROOT), "strain_step": abs(PATH[0]), "steps": len(PATH),
        "stepping": STEPPING, "loose_pressure": FRACTION, "loose_stiffness": STIFFNESS,
        "p0": rows[0]["p_driver"], "dt": dt, "steps_loose": len(loose), "steps_without_contact": len(free),
        "loose_with_contacts_above_max_unbalanced": sum(r["contacts"] > 0 and r["unbalanced_direct"]
                                                        > STEPPING["max_unbalanced"] for r in loose),
        # without a contact no force acts: a disk keeps its speed about the affine field, undamped
        "max_speed_without_contact": speed, "drift_per_dem_step_without_contact": speed * dt,
        "first_loose_strain_xx": loose[0]["strain_xx"], "confined_again_strain_xx": after[0]["strain_xx"],
        "p_confined_again": after[0]["p_driver"],
        "p_at_zero_strain_reloaded": next(r["p_driver"] for r in after if abs(r["strain_xx"]) < 1e-12),
        "p_end": body[-1]["p_driver"], "strain_xx_end": body[-1]["strain_xx"],
        "max_abs_p_driver_minus_direct": max(abs(r["p_driver"] - r["p_direct"]) for r in body),
        "max_abs_q_driver_minus_direct": max(abs(r["q_driver"] - r["q_direct"]) for r in body),
    }


def figure(rows, path):
    e = 100 * np.array([r["volumetric_strain"] for r in rows])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    unload = np.array([r["step"] <= PATH.count(PATH[0]) for r in rows])
    for mask, style, what in ((unload, "-", "unloading"), (~unload | (e == e[unload].max()), "--", "reloading")):
        a1.plot(e[mask], [r["p_driver"] / 1e3 for r, m in zip(rows, mask) if m], "k" + style, label=f"driver, {what}")
    a1.plot(e, [r["p_direct"] / 1e3 for r in rows], "o", mfc="none", color="tab:red", ms=5, label="direct DEM")
    loose = np.array([r["loose"] for r in rows], dtype=bool)
    a1.plot(e[loose], [r["p_driver"] / 1e3 for r in rows if r["loose"]], "s", color="tab:blue", ms=4,
            label="loose (driver)")
    a1.set_xlabel("volumetric strain (%, extension positive)")
    a1.set_ylabel("mean stress p (kPa, compression positive)")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.plot(range(len(rows)), [r["contacts"] if r["contacts"] != "" else np.nan for r in rows], ".-")
    a2.set_xlabel("step")
    a2.set_ylabel("contacts")
    a2.grid(alpha=0.3)
    fig.suptitle("One 100-disk RVE unloaded past zero mean stress and reloaded")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    os.makedirs(OUT, exist_ok=True)
    initial, driver = driver_path()
    s0_direct, direct = direct_path()
    rows = rows_of(initial, driver, s0_direct, direct)
    summary = headline(rows, direct[0]["dt"])
    with open(os.path.join(OUT, "unload_reload.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows({k: (repr(float(v)) if isinstance(v, float) else v) for k, v in r.items()} for r in rows)
    with open(os.path.join(OUT, "unload_reload.json"), "w") as f:
        json.dump(summary, f, indent=1, sort_keys=True)
    figure(rows, os.path.join(OUT, "unload_reload.png"))
    print(json.dumps(summary, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
