"""Stored values for the physics regression test (tests/test_regression.py).

The reduced case (2 x 4 elements, 32 RVEs of 100 disks, smooth platens, 3 % axial
strain, continue trials) is run on packings of seeds 1, 2 and 3. Seed 1's platen curve
is stored; the tolerances are the largest relative departures of seeds 2 and 3 from it,
step by step, over the first 1 %, up to the peak and over the whole curve: the run-to-run variation of the
method itself (another packing of the same recipe), which a change that breaks the
physics exceeds.

    .venv/bin/python -m bench.regression_reference   # rewrites tests/data/reduced_curve.json
"""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

from multiscale import analysis

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OVERRIDES = ["geometry.nx=2", "geometry.ny=4", "loading.target_axial_strain=0.03", "material.trial_mode=continue",
             "output.fields_every=0", "output.checkpoint_every=0", "output.gauss_every=0"]
OUT = os.path.join(ROOT, "tests", "data", "reduced_curve.json")
EARLY = 0.01  # the first 1 % of axial strain: the seeds agree best there


def run(seed, tmp):
    packing = os.path.join(tmp, f"rve_100_s{seed}.yade.bin")
    subprocess.run([sys.executable, "-m", "yade_scripts.prepare_rve", "--particles", "100", "--seed", str(seed),
                    "--out", packing], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    out = os.path.join(tmp, f"run_s{seed}")
    args = [sys.executable, "-m", "multiscale", "run", "cases/biaxial_smooth.toml", "--out", out,
            "--set", f"material.packing={packing}"]
    for o in OVERRIDES:
        args += ["--set", o]
    subprocess.run(args, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return analysis.platen_curve(out)


def main():
    with tempfile.TemporaryDirectory() as tmp:
        curves = {s: run(s, tmp) for s in (1, 2, 3)}
    e, s1 = curves[1]
    pre = e <= e[np.argmax(s1)]
    dev = [np.abs(np.interp(e, *curves[s]) / s1 - 1) for s in (2, 3)]
    spread = max(float(d.max()) for d in dev)
    pre_spread = max(float(d[pre].max()) for d in dev)
    early_spread = max(float(d[e <= EARLY].max()) for d in dev)
    data = {"overrides": OVERRIDES, "seed": 1, "particles": 100, "axial_strain": e.tolist(),
            "platen_stress_compression_positive": s1.tolist(), "seed_spread": spread,
            "pre_peak_seed_spread": pre_spread, "peak_axial_strain": float(e[np.argmax(s1)]),
            "early_axial_strain": EARLY, "early_seed_spread": early_spread,
            "other_seeds": {str(k): {"axial_strain": v[0].tolist(), "platen_stress": v[1].tolist()}
                            for k, v in curves.items() if k != 1}}
    with open(OUT, "w") as f:
        json.dump(data, f, indent=1)
    print(f"stored {len(e)} points in {OUT}; largest departure of seeds 2, 3 from seed 1: {100 * spread:.1f} % "
          f"({100 * pre_spread:.1f} % up to the peak at {100 * data['peak_axial_strain']:.1f} %)")


if __name__ == "__main__":
    main()
