"""The FEM driving real YADE workers on a tiny case, through the command line."""
import csv
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from conftest import ROOT

TINY = """
[problem]
type = "biaxial"
width = 0.05
height = 0.1
nx = 2
ny = 1
platens = "smooth"
confining_pressure = 1e5
[loading]
increment = 1e-3
target = {target}
[material]
type = "rve"
packing = "{packing}"
workers = 2
[output]
fields_every = 1
checkpoint_every = 2
gauss_every = 1
"""


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "multiscale", "run", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_case(tmp_path_factory, rve60):
    d = tmp_path_factory.mktemp("tiny")
    case = d / "tiny.toml"
    case.write_text(TINY.format(target=0.003, packing=rve60))
    out = d / "run"
    r = run_cli(str(case), "--out", str(out))
    assert r.returncode == 0, r.stderr
    return case, out


def test_tiny_case_converges_and_compresses(tiny_case):
    case, out = tiny_case
    rec = rows(out / "platen.csv")
    assert [int(r["step"]) for r in rec] == [1, 2, 3]
    assert abs(float(rec[-1]["axial_strain"]) - 0.003) < 1e-12
    stresses = [-float(r["platen_stress"]) for r in rec]
    assert stresses[0] > 1.05e5 and stresses == sorted(stresses)  # rising above the confinement
    assert all(int(r["dem_steps_total"]) > 0 and int(r["newton_iterations"]) >= 1 for r in rec)
    with h5py.File(out / "gauss.h5", "r") as f:
        last = f[sorted(f.keys())[-1]]
        sxx = last["stress"][:, 0]
        assert last["stress"].shape == (8, 3)
        # drained: the lateral stress at the Gauss points stays near the 100 kPa confinement
        # (its mean equals it by equilibrium with smooth platens, up to the Newton tolerance)
        assert abs(sxx.mean() + 1e5) < 0.02e5, sxx
        assert np.all(np.abs(sxx + 1e5) < 0.1e5), sxx
        assert np.all(last["void_ratio"][:] > 0.1)
    log = (out / "run.log").read_text()
    assert "step    3" in log and "ETA" in log and "iter" in log
    assert os.path.isfile(out / "fields.xdmf") and os.path.isfile(out / "case.toml")


def test_resume_equals_uninterrupted(tiny_case, tmp_path):
    case, full = tiny_case
    part = tmp_path / "part"
    # the same case stopped after 2 steps (its last checkpoint), then resumed to the target
    r = run_cli(str(case), "--out", str(part), "--set", "loading.target=0.002")
    assert r.returncode == 0, r.stderr
    r = run_cli(str(case), "--resume", str(part))
    assert r.returncode == 0, r.stderr
    a, b = rows(full / "platen.csv"), rows(part / "platen.csv")
    assert len(a) == len(b) == 3
    for x, y in zip(a, b):
        # the same path (iterations, DEM steps, cut-backs) and the same numbers to round-off
        for k in ("newton_iterations", "dem_steps_total", "cutbacks", "carried"):
            assert x[k] == y[k], (k, x[k], y[k])
        for k in ("axial_strain", "platen_stress", "lateral_stress", "residual"):
            assert abs(float(x[k]) - float(y[k])) <= 1e-10 * abs(float(x[k])), (k, x[k], y[k])


def test_missing_packing_is_a_case_error(tmp_path):
    case = tmp_path / "bad.toml"
    case.write_text(TINY.format(target=0.003, packing=str(tmp_path / "nope.yade.bin")))
    r = run_cli(str(case), "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "material.packing" in r.stderr
