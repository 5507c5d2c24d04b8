"""Where the methods fail: each failure mode provoked on a tiny case, and the project's response."""
import csv
import subprocess
import sys
import textwrap

from conftest import ROOT
from test_multiscale_yade import TINY, run_cli


def case_file(tmp_path, packing, target=0.003):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY.format(target=target, packing=packing))
    return str(p)


def platen_rows(out):
    with open(out / "platen.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_load_step_too_large_for_newton_recovers_by_cutback(tmp_path, rve60):
    out = tmp_path / "run"
    r = run_cli(case_file(tmp_path, rve60, 0.016), "--out", str(out), "--set", "loading.increment=8e-3",
                "--set", "newton.max_iterations=4")
    assert r.returncode == 0, r.stderr
    rows = platen_rows(out)
    assert int(rows[0]["cutbacks"]) >= 1 and float(rows[0]["axial_strain"]) < 8e-3
    assert abs(float(rows[-1]["axial_strain"]) - 0.016) < 1e-12
    assert "cutting the increment" in (out / "run.log").read_text()


def test_too_few_dem_steps_stop_with_the_cause(tmp_path, rve60):
    """An inertial (non-quasi-static) RVE response is never accepted, and cutting the
    increment cannot cure it (the rate is the cause): a clear stop naming the knobs."""
    out = tmp_path / "run"
    r = run_cli(case_file(tmp_path, rve60), "--out", str(out), "--set", "material.dem_steps_per_strain=2e3",
                "--set", "material.max_relax_steps=0")
    assert r.returncode == 1
    assert "not quasi-static" in r.stderr and "raise material.dem_steps_per_strain" in r.stderr
    assert "a smaller increment would not help" in r.stderr
    assert platen_rows(out) == []  # nothing accepted, the file is intact


def test_relaxation_brings_fast_rves_back_to_equilibrium(tmp_path, rve60):
    out = tmp_path / "run"
    r = run_cli(case_file(tmp_path, rve60), "--out", str(out), "--set", "material.dem_steps_per_strain=2e3")
    assert r.returncode == 0, r.stderr
    rows = platen_rows(out)
    assert all(float(x["max_unbalanced"]) <= 0.02 for x in rows)
    # 2 DEM steps per 1e-3 increment would be all without relaxation: 8 RVEs x iterations x 2
    assert sum(int(x["dem_steps_total"]) for x in rows) > 10 * sum(8 * 2 * int(x["newton_iterations"]) for x in rows)


def test_unstable_time_step_is_refused(tmp_path, rve60):
    # the recipe refuses to save a packing whose time step is above the stable limit
    r = subprocess.run([sys.executable, "-m", "yade_scripts.prepare_rve", "--particles", "60", "--timestep-factor", "1.5",
                        "--out", str(tmp_path / "fast.yade.bin")], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 1 and "above the packing's stable limit" in r.stderr and "timestep_factor" in r.stderr
    assert not (tmp_path / "fast.yade.bin").exists()
    # a smaller step is slower to consolidate (no contact for a while), not unstable
    slow = tmp_path / "slow.yade.bin"
    r = subprocess.run([sys.executable, "-m", "yade_scripts.prepare_rve", "--particles", "60", "--timestep-factor", "0.5",
                        "--out", str(slow)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0 and slow.exists(), r.stderr
    # a packing edited by hand to an unstable step is refused at load, before any trial
    bad = tmp_path / "edited.yade.bin"
    code = textwrap.dedent(f"""
        from yade_scripts import dem
        dem.O.load({rve60!r})
        dem.O.dt *= 3
        dem.O.save({str(bad)!r})
    """)
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)
    r = run_cli(case_file(tmp_path, str(bad)), "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "material.packing" in r.stderr and "above the stable limit" in r.stderr
