"""Runs launched by mpirun: the FEM on rank 0, RVE workers on every rank, the same numbers as
a single-process run; a killed rank leaves no process behind and the run resumes."""
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from conftest import ROOT
from multiscale.mpi import launcher_env
from test_multiscale_yade import TINY, _wait_for_step, rows, run_cli, same_history

pytestmark = pytest.mark.skipif(subprocess.run(["which", "mpirun"], capture_output=True).returncode != 0,
                                reason="mpirun is not installed")


def mpirun(n, *args, wait=True):
    cmd = ["mpirun", "-n", str(n), "--oversubscribe", sys.executable, "-m", "multiscale", "run", *args]
    if not wait:
        return subprocess.Popen(cmd, cwd=ROOT, env=launcher_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)
    return subprocess.run(cmd, cwd=ROOT, env=launcher_env(), capture_output=True, text=True, timeout=600)


def test_linear_elastic_under_mpirun_1_2_3_is_the_serial_solution(tmp_path):
    case = os.path.join(ROOT, "cases", "tiny_elastic.toml")
    assert run_cli(case, "--out", str(tmp_path / "serial")).returncode == 0
    for n in (1, 2, 3):
        r = mpirun(n, case, "--out", str(tmp_path / f"n{n}"))
        assert r.returncode == 0, r.stdout + r.stderr
        same_history(tmp_path / "serial", tmp_path / f"n{n}")  # bitwise, so within 1e-10 too


@pytest.fixture
def longer(tmp_path, rve60):
    """20 steps: a run the launcher's teardown cannot outrun once a rank or host is gone (a worker
    promoted at a commit outlives its rank and would serve the driver to the end)."""
    case = tmp_path / "longer.toml"
    case.write_text(TINY.format(target=0.02, packing=rve60))
    return case


@pytest.fixture
def tiny(tmp_path, rve60):
    case = tmp_path / "tiny.toml"
    case.write_text(TINY.format(target=0.004, packing=rve60))  # 2 workers, a checkpoint every 2 steps
    return case


def test_rves_under_mpirun_are_bitwise_the_local_run_with_as_many_workers(tmp_path, tiny):
    assert run_cli(str(tiny), "--out", str(tmp_path / "local")).returncode == 0
    r = mpirun(2, str(tiny), "--out", str(tmp_path / "mpi"), "--set", "material.workers=0")  # one per rank
    assert r.returncode == 0, r.stdout + r.stderr
    log = (tmp_path / "mpi" / "run.log").read_text()
    assert re.search(r"on 2 workers over 2 MPI ranks \(rank 0 pid \d+ on .*, rank 1 pid \d+ on .*\), listening on "
                     r"127\.0\.0\.1:\d+", log), log[:2000]
    same_history(tmp_path / "local", tmp_path / "mpi")


def same_as_undisturbed(full, part, every=2):
    """A resumed run against the undisturbed one: bitwise when it resumed from a checkpoint the
    undisturbed run also wrote (every `every` steps); from a stop's checkpoint (mpirun sends the
    driver SIGTERM) bitwise up to it, then only to round-off (docs/reliability.md)."""
    with open(part / "run_summary.json") as f:
        step = json.load(f)["resumes"][-1]["from_step"]
    if step % every == 0:
        return same_history(full, part)
    a, b = rows(full / "platen.csv"), rows(part / "platen.csv")
    end = float(a[-1]["axial_strain"])
    assert len(b) > step and abs(float(b[-1]["axial_strain"]) - end) < 1e-9 * end  # on to the same end
    # past a round-off difference the two may not even take the same steps (one cuts back where
    # the other need not), so only the rows before the resume are compared
    for x, y in zip(a[:step], b[:step]):
        x.pop("wall_time_s"), y.pop("wall_time_s")
        assert x == y


def run_processes(run):
    """(pid, command line) of the processes of a run: those whose command line names its folder,
    and its RVE workers (theirs name the driver's address, which run.log gives)."""
    address = re.search(r"listening on (\S+:\d+)", (run / "run.log").read_text()).group(1)
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit() and int(d) != os.getpid():
            try:
                with open(f"/proc/{d}/cmdline", "rb") as f:
                    cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if str(run) in cmd or f"--connect {address} " in cmd:
                out.append((int(d), cmd))
    return out


def test_a_killed_rank_ends_the_job_without_orphans_and_the_run_resumes(tmp_path, longer):
    full, part = tmp_path / "full", tmp_path / "part"
    assert mpirun(2, str(longer), "--out", str(full)).returncode == 0
    proc = mpirun(2, str(longer), "--out", str(part), wait=False)
    _wait_for_step(proc, part, 3)
    log = (part / "run.log").read_text()
    rank1 = int(re.search(r"rank 1 pid (\d+)", log).group(1))
    os.kill(rank1, signal.SIGKILL)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0 and len(rows(part / "platen.csv")) < 20  # it ended before its end
    assert re.search(r"rank 1 .*(exited on signal 9|killed)", out, re.I | re.S), out
    deadline = time.time() + 10
    while time.time() < deadline and run_processes(part):
        time.sleep(0.1)
    assert not run_processes(part)
    r = mpirun(2, str(longer), "--resume", str(part))
    assert r.returncode == 0, r.stdout + r.stderr
    same_as_undisturbed(full, part)
