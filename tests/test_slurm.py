"""The example job script under a real Slurm (bench/slurm_local.sh: controller and node on this
host). `make test-slurm` starts Slurm, runs this file and stops it; elsewhere it is skipped.

The job is given a two-minute limit with the warning a minute before it, as a user edits the
script (node count, time): it checkpoints at the warning, submits itself again, and the chain
of jobs finishes the run. Up to the first stop it is bitwise the run made without Slurm (a
checkpoint where the undisturbed run had none continues it only to round-off:
docs/reliability.md)."""
import json
import os
import re
import subprocess
import time

import pytest

from conftest import ROOT
from test_multiscale_yade import rows, run_cli

pytestmark = pytest.mark.skipif(os.environ.get("MULTISCALE_SLURM") != "1",
                                reason="make test-slurm runs it (it needs a Slurm controller and node)")
CASE = """
[problem]
type = "biaxial"
width = 0.05
height = 0.1
nx = 6
ny = 12
platens = "smooth"
confining_pressure = 1e5
[loading]
increment = 1e-3
target = 0.05
[material]
type = "rve"
packing = "{packing}"
trial_mode = "continue"
max_unbalanced = 0.05
max_relax_steps = 20000
[newton]
predictor = "previous"
criterion = "displacement"
residual_cap = 0.1
carry_imbalance = true
carry_after = 8
[output]
fields_every = 0
checkpoint_every = 10
gauss_every = 1
"""
# 288 RVEs of 100 disks to 5 %: over a minute on two cores, so the warning, a minute before the limit
# of two, comes first; further, a resumed run (round-off apart) may tear a 100-disk RVE apart
STEPS = 50


def test_the_example_job_checkpoints_at_the_warning_resubmits_itself_and_finishes(tmp_path, rve100):
    case = tmp_path / "case.toml"
    case.write_text(CASE.format(packing=rve100))
    assert run_cli(str(case), "--out", str(tmp_path / "local"), "--workers", "2").returncode == 0
    script = open(os.path.join(ROOT, "examples", "slurm", "run.sbatch")).read()
    for key, value in (("nodes", "1"), ("time", "2"), ("signal", "USR1@60"),
                       ("output", str(tmp_path / "job-%j.out"))):
        script, n = re.subn(rf"^#SBATCH --{key}=.*$", f"#SBATCH --{key}={value}", script, flags=re.M)
        assert n == 1, key
    job = tmp_path / "run.sbatch"
    job.write_text(script)
    run = tmp_path / "slurm"
    env = dict(os.environ, CASE=str(case), RUN=str(run))
    subprocess.run(["sbatch", "--wait", str(job)], cwd=ROOT, env=env, check=True, capture_output=True, timeout=300)
    deadline = time.time() + 600  # the jobs it submitted after itself
    while subprocess.run(["squeue", "-h"], capture_output=True, text=True).stdout.strip():
        assert time.time() < deadline, "the resubmitted jobs did not finish"
        time.sleep(2)
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("job-*.out")))
    assert "resubmitting" in logs and "stopped by signal SIGUSR1" in logs, logs[-3000:]
    with open(run / "run_summary.json") as f:
        summary = json.load(f)
    assert len(summary["resumes"]) >= 1, summary
    assert "stopped by signal SIGUSR1" in (run / "run.log").read_text()
    a, b = rows(tmp_path / "local" / "platen.csv"), rows(run / "platen.csv")
    # to the target, step by step (a cut-back adds steps: the run without Slurm says how many)
    assert [r["step"] for r in b] == [str(i) for i in range(1, len(b) + 1)]
    assert abs(float(b[-1]["axial_strain"]) - STEPS * 1e-3) < 1e-9
    first = summary["resumes"][0]["from_step"]
    for x, y in zip(a[:first], b[:first]):
        x.pop("wall_time_s"), y.pop("wall_time_s")
        assert x == y
