"""Real YADE workers: rollback, commit, wrong secrets, bad requests, process hygiene."""
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import wire_fuzz
from conftest import ROOT, alive_groups, in_fresh_process
import multiscale
from multiscale import cases, protocol
from multiscale.rve import inertial_rate
from multiscale.workers import WorkerError
from rve_options import checked_rve_material

STEP = np.array([0.0, -1e-3, 0.0])


def test_wrong_secret_is_refused():
    chan, proc = wire_fuzz.raw_worker(protocol.new_secret())
    with pytest.raises(protocol.ProtocolError, match="wrong secret"):
        protocol.driver_handshake(chan, protocol.new_secret())
    assert proc.wait(30) == 2
    assert "cannot join the driver" in proc.stderr.read()


def test_bad_requests_get_clear_errors_and_garbage_ends_the_worker(rve60):
    secret = protocol.new_secret()
    chan, proc = wire_fuzz.raw_worker(secret)
    try:
        protocol.driver_handshake(chan, secret)
        chan.send({"op": "load", "id": 1, "paths": [rve60, rve60]})
        h, arr = chan.recv()
        assert h["op"] == "ok" and h["count"] == 2 and arr["dim"].tolist() == [2, 2]  # the packings' dimension
        for head, arrays, msg in [
            ({"op": "frobnicate", "id": 2}, None, "unknown operation"),
            ({"op": "trial", "id": 3}, {"dstrain": np.zeros((3, 3))}, r"shape \(2, 3\)"),
            ({"op": "trial", "id": 4}, {"dstrain": np.full((2, 3), np.nan)}, "NaN"),
            ({"op": "commit", "id": 5}, None, "no trial to commit"),
            ({"op": "load", "id": 6, "paths": ["/nonexistent.yade.bin"]}, None, "does not exist"),
            # stepping values: the worker's own checks, naming the case keys they come from
            ({"op": "load", "id": 8, "paths": [rve60, rve60], "dem_steps_per_strain": -1.0}, None,
             r"material\.dem_steps_per_strain must be > 0"),
            ({"op": "load", "id": 9, "paths": [rve60, rve60], "probe_strain": 0.1}, None,
             r"material\.probe_strain must be <= 0\.05"),
            # per-RVE strain rates: one positive rate each, at most RATE_FACTOR x k (1e5 here)
            ({"op": "trial", "id": 10}, {"dstrain": np.zeros((2, 3)), "rate": np.array([1e5, 0.0])}, r"'rate' must"),
            ({"op": "trial", "id": 11}, {"dstrain": np.zeros((2, 3)), "rate": np.full(2, 5e5)}, r"in \(0, 400000\]"),
            ({"op": "trial", "id": 12}, {"dstrain": np.zeros((2, 3)), "rate": np.ones(3)}, r"shape \(2,\)"),
        ]:
            chan.send(head, arrays)
            h, _ = chan.recv()
            assert h["op"] == "error" and h["id"] == head["id"], h
            assert re.search(msg, h["error"]), h["error"]
        # still serving after all that
        chan.send({"op": "trial", "id": 7}, {"dstrain": np.tile(STEP, (2, 1))})
        h, arr = chan.recv()
        assert h["op"] == "ok" and arr["stress"].shape == (2, 3)
        # a frame that is not ours: the worker says why and exits cleanly
        chan.sock.sendall(b"\x00" * 64)
        h, _ = chan.recv()
        assert h["op"] == "error" and h["fatal"] and "magic" in h["error"]
        assert proc.wait(30) == 3
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


def test_rollback_is_exact_and_commit_continues(rve60):
    with checked_rve_material(rve60, 3, workers=1) as pool:
        de = np.tile(STEP, (3, 1))
        s1, t1 = pool.evaluate(de)
        s2, t2 = pool.evaluate(de * 0.5)
        s3, t3 = pool.evaluate(de)
        assert np.array_equal(s1, s3) and np.array_equal(t1, t3)
        assert not np.allclose(s1, s2)
        pool.commit()
        np.testing.assert_array_equal(pool.stress, s1)
        s4, _ = pool.evaluate(de)
        pool.commit()
        assert pool.diagnostics["dem_steps"].tolist() == [101, 101, 101]  # 100 strained, 1 at rest
    # the same two increments applied in one process, without any rollback machinery
    code = textwrap.dedent(f"""
        import numpy as np
        from yade_scripts import dem
        dem.O.load({rve60!r})
        for _ in range(2):
            dem.apply_strain(np.array({STEP.tolist()}), 1e5, 2)
        print(*[float(x).hex() for x in dem.stress_and_tangent_yade()[0]])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    direct = np.array([float.fromhex(x) for x in out.split()])
    np.testing.assert_array_equal(s4[0], direct)
    assert not np.allclose(s4[0], s1[0])


def test_unchanged_rves_are_skipped_and_their_change_adds_up(rve60):
    de = np.tile(STEP, (3, 1))
    small, large = np.array([1e-6, 0, 0]), np.array([0, -2e-5, 0])
    with checked_rve_material(rve60, 3, workers=1, trial_mode="continue", skip_below=1e-5) as pool:
        s1, t1 = pool.evaluate(de)
        s2, t2 = pool.evaluate(de + np.array([small, large, 0 * small]))
        assert pool.diagnostics["dem_steps"].tolist()[::2] == [0, 0] and pool.diagnostics["dem_steps"][1] > 0
        np.testing.assert_array_equal(s2[[0, 2]], s1[[0, 2]])
        np.testing.assert_array_equal(t2[[0, 2]], t1[[0, 2]])
        assert not np.allclose(s2[1], s1[1])
        s3, _ = pool.evaluate(de + np.array([small + large, large, 0 * small]))  # RVE 0 now runs all of it
        assert pool.timing["skipped"] == 4  # RVEs 0, 2, then 1, 2
    with checked_rve_material(rve60, 3, workers=1, trial_mode="continue") as pool:
        pool.evaluate(de)
        direct, _ = pool.evaluate(de + np.array([small + large, large, 0 * small]))
    np.testing.assert_array_equal(s3[0], direct[0])
    with pytest.raises(cases.CaseError, match="material.skip_strain_change must be 0 unless material.trial_mode"):
        checked_rve_material(rve60, 1, workers=1, trial_mode="rollback", skip_below=1e-5)
    with pytest.raises(cases.CaseError, match=r"material\.probe_strain must be <= 0\.05"):
        checked_rve_material(rve60, 1, workers=1, tangent="perturbation", probe_strain=0.1)
    with pytest.raises(cases.CaseError, match="material.trial_mode must be one of"):
        checked_rve_material(rve60, 1, workers=1, trial_mode="forward")


def test_inertial_rate_keeps_the_inertial_number():
    p0 = np.array([-1e5, -1e5, 0.0])  # Mandel, compression negative
    stress = np.array([p0, 4 * p0, p0 / 4, 100 * p0, -p0, [-3e5, -1e5, 5e4]])
    rate = inertial_rate(1e5, np.tile(p0, (len(stress), 1)), stress)
    # p = p0 gives k exactly; k sqrt(p0/p) between; k/4..4k at the ends and without compression;
    # the deviator does not count (mean stress 2e5 in the last row)
    np.testing.assert_allclose(rate, [1e5, 5e4, 2e5, 2.5e4, 4e5, 1e5 / np.sqrt(2)], rtol=1e-15)
    assert rate[0] == 1e5


def test_inertial_strain_rate_sets_each_rves_dem_steps_by_its_pressure(rve60):
    """The first step (every RVE at its initial stress) is bitwise the constant rate's; after a
    committed compression each RVE takes ceil(k sqrt(p0/p) |de|) + 1 steps, p its committed stress."""
    de = np.array([[0.0, -2e-3, 0.0], [0.0, -1e-3, 0.0]])
    out = {}
    for rate in ("constant", "inertial"):
        with checked_rve_material(rve60, 2, workers=1, trial_mode="continue", strain_rate=rate, max_unbalanced=1.0) as pool:
            first = pool.evaluate(de)
            first_steps = pool.diagnostics["dem_steps"].copy()
            pool.commit()
            expect = np.ceil(inertial_rate(pool.k, pool.initial_stress, pool.stress) * 1e-3).astype(int) + 1
            pool.evaluate(np.tile([0.0, -1e-3, 0.0], (2, 1)))
            out[rate] = first, first_steps, pool.diagnostics["dem_steps"].copy(), expect
    for a, b in zip(out["constant"][0], out["inertial"][0]):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(out["constant"][1], out["inertial"][1])
    assert out["constant"][2].tolist() == [101, 101]
    # the RVE compressed twice as much carries more mean stress and strains faster
    assert out["inertial"][2].tolist() == out["inertial"][3].tolist()
    assert out["inertial"][2][0] < out["inertial"][2][1] < 101
    with pytest.raises(cases.CaseError, match="material.strain_rate must be one of"):
        checked_rve_material(rve60, 1, workers=1, strain_rate="adaptive")


def test_initial_tangent_is_kept_and_a_torn_rve_is_loose(rve60):
    from multiscale.material import TrialError
    with checked_rve_material(rve60, 2, workers=1, tangent="initial") as pool:
        loaded = pool.tangent.copy()
        s, t = pool.evaluate(np.tile(STEP, (2, 1)))
        np.testing.assert_array_equal(t, loaded)
        pool.commit()
        np.testing.assert_array_equal(pool.tangent, loaded)
        # an RVE pulled apart carries no stress and is loose: the regularising tangent, no error
        # (tests/test_loose_points.py follows one through unloading and reloading)
        s, t = pool.evaluate(np.array([[0.0, 0.0, 0.0], [0.05, 0.05, 0.0]]))
        assert pool.diagnostics["contacts"][1] == 0 and pool.diagnostics["loose"].tolist() == [False, True]
        assert np.all(s[1] == 0.0)
        np.testing.assert_array_equal(t, [loaded[0], pool.loose_stiffness * loaded[1]])
        pool.rollback()
        # a diverging iterate is a failed attempt (cut back), never k x strain DEM steps per RVE
        with pytest.raises(TrialError, match=r"strain increment of 0\.6 at Gauss point 0 \(more than 0\.5"):
            pool.evaluate(np.array([[0.0, -0.6, 0.0], [0.0, 0.0, 0.0]]))
        pool.rollback()  # the committed state is intact: the next trial works
        s2, _ = pool.evaluate(np.tile(STEP, (2, 1)))
        assert np.all(np.isfinite(s2)) and pool.diagnostics["contacts"].min() > 0


def test_perturbation_tangent_leaves_the_trial_state_untouched(rve60):
    de = np.tile(STEP, (2, 1))
    runs = {}
    for kind, probe in (("kr", 1e-4), ("perturbation", 1e-6), ("perturbation", 1e-4)):
        with checked_rve_material(rve60, 2, workers=1, tangent=kind, probe_strain=probe) as pool:
            s1, t1 = pool.evaluate(de)
            steps = pool.diagnostics["dem_steps"].copy()
            pool.commit()
            s2, _ = pool.evaluate(de)
            runs[kind, probe] = (s1, t1, s2, steps)
    kr = runs["kr", 1e-4]
    for probe in (1e-6, 1e-4):
        s1, t1, s2, steps = runs["perturbation", probe]
        np.testing.assert_array_equal(s1, kr[0])  # the probes ran in copies of the trial state
        np.testing.assert_array_equal(s2, kr[2])
        per_probe = {1e-6: 2 + 1, 1e-4: 10 + 1}[probe]  # min_dem_steps or k * probe, then 1 at rest
        assert (steps - kr[3]).tolist() == [4 * per_probe] * 2  # a zero probe and three along the axes
    # a tiny probe sees the contacts' elastic stiffness (the KR tangent); a larger one, sliding too
    elastic, larger = runs["perturbation", 1e-6][1], runs["perturbation", 1e-4][1]
    d = np.diagonal(kr[1], axis1=1, axis2=2)
    np.testing.assert_allclose(np.diagonal(elastic, axis1=1, axis2=2), d, rtol=0.25)
    assert np.all(np.diagonal(larger, axis1=1, axis2=2) < np.diagonal(elastic, axis1=1, axis2=2))


def test_tangent_refresh_step_keeps_the_first_trials_tangent(rve60):
    de = np.tile(STEP, (2, 1))
    tangents = {}
    for refresh in ("trial", "step"):
        with checked_rve_material(rve60, 2, workers=1, trial_mode="continue", tangent_refresh=refresh) as pool:
            _, t1 = pool.evaluate(de)
            s2, t2 = pool.evaluate(1.5 * de)  # a continued trial
            pool.rollback()
            _, t3 = pool.evaluate(de)  # a new step: a new tangent
            tangents[refresh] = (t1, s2, t2, t3)
    t1, s2, t2, t3 = tangents["step"]
    np.testing.assert_array_equal(t2, t1)
    np.testing.assert_array_equal(t3, tangents["trial"][0])
    assert not np.array_equal(tangents["trial"][2], t1)  # refreshed per trial it moves
    np.testing.assert_array_equal(s2, tangents["trial"][1])  # the stresses do not depend on it
    with pytest.raises(cases.CaseError, match="material.tangent_refresh must be 'trial' unless"):
        checked_rve_material(rve60, 1, workers=1, trial_mode="rollback", tangent_refresh="step")


def test_one_and_two_workers_agree(rve60):
    de = np.array([[0.0, -1e-3, 0.0], [2e-4, -8e-4, 1e-4], [0.0, -5e-4, -3e-4], [1e-4, 1e-4, 0.0]])
    results = []
    for w in (1, 3):  # RVEs dealt round-robin: 3 workers hold 2, 1 and 1
        with checked_rve_material(rve60, 4, workers=w) as pool:
            s, t = pool.evaluate(de)
            pool.commit()
            s2, t2 = pool.evaluate(de)
            results.append((s, t, s2, t2, pool.micro_state()))
    for a, b in zip(results[0][:4], results[1][:4]):
        np.testing.assert_array_equal(a, b)
    for k in results[0][4]:
        np.testing.assert_array_equal(results[0][4][k], results[1][4][k])


def test_a_rebalance_at_a_checkpoint_deals_by_cost_and_changes_no_number(rve60, tmp_path):
    # RVEs 0, 2, 4 strained ten times as much: round-robin gives them all to worker 0
    big = np.array([1.0, 0.1, 1.0, 0.1, 1.0, 0.1])[:, None] * np.array([0.0, -1e-3, 0.0])
    after = np.array([0.5, 0.2, 0.1, 0.3, 0.4, 0.6])[:, None] * np.array([2e-4, -1e-3, 0.0])
    answers = {}
    for rebalance in (False, True):
        with checked_rve_material(rve60, 6, workers=2, rebalance=rebalance) as pool:
            assert [p.tolist() for p in pool.parts] == [[0, 2, 4], [1, 3, 5]]
            pool.evaluate(big)
            pool.commit()
            os.makedirs(tmp_path / f"r{rebalance}")
            pool.save_state(str(tmp_path / f"r{rebalance}"))
            pids = list(pool.pids)
            pool.load_state(str(tmp_path / f"r{rebalance}"))  # what a checkpoint does next
            assert pool.timing["rebalances"] == int(rebalance) and pool.timing["respawns"] == 1
            assert not set(pids) & set(pool.pids)  # new processes read the packings
            if rebalance:  # the dearest one each, then the cheap ones to the lighter worker
                assert [p.tolist() for p in pool.parts] == [[0, 4], [1, 2, 3, 5]], pool.parts
            answers[rebalance] = (pool.evaluate(after), pool.micro_state()["void_ratio"])
    (s0, t0), v0 = answers[False]
    (s1, t1), v1 = answers[True]
    np.testing.assert_array_equal(s0, s1)
    np.testing.assert_array_equal(t0, t1)
    np.testing.assert_array_equal(v0, v1)


def test_bad_strain_arrays_are_clear_errors(rve60):
    with checked_rve_material(rve60, 2, workers=1) as pool:
        with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
            pool.evaluate(np.zeros((2, 2)))
        with pytest.raises(ValueError, match="NaN"):
            pool.evaluate(np.array([[0, np.nan, 0], [0, 0, 0]]))
        with pytest.raises(RuntimeError, match="commit"):
            pool.commit()


def test_micro_state_and_saved_packings(rve60, tmp_path):
    with checked_rve_material(rve60, 2, workers=2) as pool:
        ms = pool.micro_state()
        assert set(ms) >= {"void_ratio", "coordination", "fabric", "rotation"}
        assert 0.1 < ms["void_ratio"][0] < 0.3 and 3 < ms["coordination"][0] < 6
        np.testing.assert_allclose(ms["fabric"][:, 0] + ms["fabric"][:, 1], 1.0)
        pool.evaluate(np.tile(STEP, (2, 1)))
        pool.commit()
        s_committed = pool.stress.copy()
        pool.evaluate(np.tile(STEP * 3, (2, 1)))  # pending trial must not leak into the saved state
        paths = [str(tmp_path / "a.yade.bin"), str(tmp_path / "b.yade.bin")]
        pool.save_packings([0, 1], paths)
        pool.commit()  # a save leaves the pending trial as it was
        assert not np.allclose(pool.stress, s_committed)
    with checked_rve_material(paths, 2, workers=1) as again:
        np.testing.assert_allclose(again.stress, s_committed, rtol=1e-12)


def test_no_orphans_on_exception_and_dead_worker_is_named(rve60):
    with pytest.raises(ZeroDivisionError):
        with checked_rve_material(rve60, 2, workers=2) as pool:
            pool.evaluate(np.tile(STEP, (2, 1)))
            pool.commit()
            pool.evaluate(np.tile(STEP, (2, 1)))  # a pending trial child too
            groups = [p.pid for p in pool.procs]
            assert alive_groups(groups) == set(groups)
            1 / 0
    assert alive_groups(groups) == set()
    with checked_rve_material(rve60, 4, workers=2) as pool:
        groups = [p.pid for p in pool.procs]
        os.killpg(pool.procs[1].pid, signal.SIGKILL)
        with pytest.raises(WorkerError, match=r"RVE worker 1 \(pid \d+, RVEs 1, 3\) died"):
            pool.evaluate(np.tile(STEP, (4, 1)))
    assert alive_groups(groups) == set()


def test_ctrl_c_leaves_no_orphans(rve60):
    code = textwrap.dedent(f"""
        import numpy as np, sys
        from multiscale.rve import RveMaterial
        with RveMaterial({rve60!r}, 4, workers=2) as pool:
            print(*[p.pid for p in pool.procs], flush=True)
            sign = 1
            while True:  # back and forth, so the cell never collapses however fast YADE runs
                pool.evaluate(np.tile([0, -1e-3 * sign, 0], (4, 1)))
                pool.commit()
                sign = -sign
    """)
    # a shell that starts jobs in the background hands them SIGINT ignored: restore the default,
    # so that the child's Python turns Ctrl-C into KeyboardInterrupt as in a terminal
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        groups = [int(g) for g in proc.stdout.readline().split()]
        time.sleep(0.5)
        assert alive_groups(groups) == set(groups)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)  # generous: a loaded machine may be slow to wind down
        assert "KeyboardInterrupt" in err
        assert alive_groups(groups) == set()
    finally:
        if proc.poll() is None:
            proc.kill()


def _family(root):
    """root and every process descended from it."""
    parent = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
    family, grew = {root}, True
    while grew:
        new = {p for p, pp in parent.items() if pp in family} - family
        family |= new
        grew = bool(new)
    return family


def _long_run_at_step_2(tmp_path, rve60):
    """A run of a tiny case with far to go, once it has finished step 2: (process, worker groups)."""
    case = tmp_path / "c.toml"
    case.write_text(f"""
[problem]
type = "biaxial"
nx = 2
ny = 1
[loading]
target = 0.5
[material]
type = "rve"
packing = "{rve60}"
workers = 2
trial_mode = "continue"
""")
    log = tmp_path / "run" / "run.log"
    proc = subprocess.Popen([sys.executable, "-m", "multiscale", "run", str(case), "--out", str(tmp_path / "run")],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (log.exists() and "step    2 " in log.read_text()):
        if time.time() > deadline or proc.poll() is not None:
            proc.kill()
            raise AssertionError("the run did not reach step 2")
        time.sleep(0.2)
    return proc, [int(g) for g in re.search(r"process groups ([\d ]+)", log.read_text()).group(1).split()]


def test_a_second_signal_stops_at_once_and_leaves_no_orphans(tmp_path, rve60):
    proc, groups = _long_run_at_step_2(tmp_path, rve60)
    try:
        proc.send_signal(signal.SIGUSR1)  # the warning signal first ...
        proc.send_signal(signal.SIGTERM)  # ... then the scheduler's SIGTERM before the run got to stop
        # the first asks for a stop at the next Newton iteration; the second comes long before it
        assert proc.wait(60) == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
    assert alive_groups(groups) == set()


def test_sigterm_stops_a_run_and_its_workers(tmp_path, rve60):
    """Batch schedulers send SIGTERM: the run stops at its next iteration, checkpoints the last
    converged step and exits 3; the pool stops its workers, files stay whole. While it runs, no
    process of it listens on anything but loopback (OpenMPI's singleton included)."""
    proc, groups = _long_run_at_step_2(tmp_path, rve60)
    try:
        assert alive_groups(groups) == set(groups)
        # nobody in: no process of the run (driver, its children, the workers) listens beyond loopback
        listening = wire_fuzz.listening(_family(proc.pid) | _family(groups[0]) | _family(groups[1]))
        assert all(ip in ("127.0.0.1", "::1") for ip, _ in listening), listening
        proc.terminate()
        assert proc.wait(60) == 3  # stopped at the next iteration, the last converged state saved
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert alive_groups(groups) == set()
    rows = (tmp_path / "run" / "platen.csv").read_text().splitlines()
    assert len(rows) >= 3 and all(len(r.split(",")) == len(rows[0].split(",")) for r in rows)
    last = len(rows) - 1
    assert re.search(rf"stopped: stopped by signal SIGTERM during step {last + 1}: results up to step {last} are "
                     rf"valid, checkpoint .*step_{last:06d}", err), err
    assert (tmp_path / "run" / "checkpoint" / f"step_{last:06d}").is_dir()


def test_the_test_process_loads_the_kernels_a_run_does():
    """Forms this process JIT-compiles go into the cache that later runs load them from, with
    tables OpenBLAS helped compute (docs/reliability.md): its kernels must be a run's
    (tests/conftest.py imports multiscale before numpy)."""
    import ctypes
    np.ones((40, 40)) @ np.ones((40, 40))
    with open("/proc/self/maps") as f:
        libs = sorted({line.split()[-1] for line in f if "libopenblas" in line})
    if not libs:
        pytest.skip("numpy's BLAS here is not OpenBLAS")
    core = ctypes.CDLL(libs[0]).openblas_get_corename
    core.restype = ctypes.c_char_p
    pinned = os.environ.get("OPENBLAS_CORETYPE")  # as multiscale set it (or the user did)
    if pinned is None:
        pytest.skip("no AVX2 and FMA here: multiscale pins nothing")
    assert core().decode().lower() == pinned.lower()


def test_openblas_kernels_are_pinned_for_the_driver_and_the_workers():
    """OpenBLAS's kernels differ in rounding from CPU to CPU; on an x86 host with AVX2 and FMA the
    driver and the worker (yade_scripts.dem) load the Haswell ones, and a user's choice is kept."""
    flags = multiscale.cpuinfo("flags").split()
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    env["OPENBLAS_VERBOSE"] = "2"  # OpenBLAS prints the core it chose when it loads
    expected = "Haswell" if {"avx2", "fma"} <= set(flags) else None
    for module in ("multiscale", "yade_scripts.dem"):
        code = f"import {module}, os, numpy; numpy.ones((40, 40)) @ numpy.ones((40, 40)); print(os.environ.get('OPENBLAS_CORETYPE'))"
        r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert r.stdout.split()[-1] == str(expected), (module, r.stdout)
        if expected:
            assert f"Core: {expected}" in r.stdout + r.stderr, (module, r.stdout, r.stderr)
    chosen = subprocess.run([sys.executable, "-c", "import multiscale, os; print(os.environ['OPENBLAS_CORETYPE'])"],
                            cwd=ROOT, env=dict(env, OPENBLAS_CORETYPE="Sandybridge"), capture_output=True, text=True)
    assert chosen.stdout.strip() == "Sandybridge"


@in_fresh_process
def test_an_rve_set_loads_steps_and_reports_in_process(rve60, tmp_path):
    """yade_scripts.rves without sockets or a trial child: a trial strains the scenes in place."""
    from yade_scripts import dem
    from yade_scripts.rves import RequestError, RveSet, Stepping, probe_tangent
    rves = RveSet()
    load = rves.load([rve60, rve60], Stepping())
    assert load["dim"].tolist() == [2, 2] and rves.size == 3 and len(rves) == 2
    assert load["stress"].shape == (2, 3) and load["tangent"].shape == (2, 3, 3)
    assert np.all(load["dt"] <= load["dt_limit"])
    head, out, stepped = rves.trial(np.tile(STEP, (2, 1)))
    assert out["dem_steps"].tolist() == [101, 101] and stepped.all() and head["skipped"] == 0
    # the same increment on a plain scene of the same packing gives the same bits
    dem.O.switchToScene(dem.O.addScene())
    dem.O.load(rve60)
    dem.apply_strain(STEP, 1e5, 2)
    s, t = dem.stress_and_tangent_yade()
    for j in (0, 1):
        np.testing.assert_array_equal(out["stress"][j], s)
        np.testing.assert_array_equal(out["tangent"][j], t)
    # an RVE outside active answers NaN unstepped
    _, lazy, stepped = rves.trial(np.tile(STEP, (2, 1)), active=np.array([True, False]))
    assert stepped.tolist() == [True, False] and lazy["dem_steps"].tolist() == [101, 0]
    assert np.isnan(lazy["stress"][1]).all() and lazy["contacts"][1] == -1
    state = rves.state()
    assert state["fabric"].shape == (2, 3) and 0.1 < state["void_ratio"][1] < 0.3
    np.testing.assert_allclose(state["fabric"][:, 0] + state["fabric"][:, 1], 1.0)
    path = str(tmp_path / "saved.yade.bin")
    assert rves.save([(0, path)]) == 1
    again = RveSet()
    assert set(again.load([path], Stepping(), own=True)) == {"dim"}  # a checkpoint: nothing to check
    np.testing.assert_allclose(again.state()["void_ratio"], state["void_ratio"][:1], rtol=1e-12)
    with pytest.raises(RequestError, match="already holds 2 RVEs"):
        rves.load([rve60], Stepping())
    (tmp_path / "junk.yade.bin").write_bytes(b"not a packing")
    with pytest.raises(RequestError, match="junk.yade.bin is not a YADE packing"):
        RveSet().load([str(tmp_path / "junk.yade.bin")], Stepping())
    with pytest.raises(RequestError, match="run_in_copy"):
        probe_tangent(RveSet(), np.array([0]), np.tile(STEP, (1, 1)))


@in_fresh_process
def test_an_rve_set_skips_small_changes_and_probes_in_copies(rve60):
    from yade_scripts import trial
    from yade_scripts.rves import RveSet, Stepping
    de = np.tile(STEP, (2, 1))
    plain, probed = RveSet(), RveSet(run_in_copy=trial.forked)
    plain.load([rve60, rve60], Stepping(skip_below=1e-5))
    probed.load([rve60, rve60], Stepping(probe=1e-4))
    _, first, _ = plain.trial(de)
    _, out, _ = probed.trial(de)
    np.testing.assert_array_equal(out["stress"], first["stress"])  # the probes ran in copies
    assert out["dem_steps"].tolist() == [101 + 4 * 11] * 2  # a zero probe and three along the axes
    assert not np.allclose(out["tangent"], first["tangent"])
    # a continued trial (previous given): RVE 0's change is below skip_below and keeps its answer
    _, second, stepped = plain.trial(np.array([[1e-6, 0.0, 0.0], [0.0, -2e-5, 0.0]]), previous=first)
    assert stepped.tolist() == [False, True] and second["dem_steps"][0] == 0
    np.testing.assert_array_equal(second["stress"][0], first["stress"][0])


@in_fresh_process  # importing the worker's checks imports YADE
def test_a_load_request_is_checked_by_the_worker_itself():
    from yade_scripts import serve
    from yade_scripts.rves import RequestError, Stepping
    s = serve.check_stepping({"min_dem_steps": 3, "probe_strain": 0, "skip_below": 1e-5}, Stepping())
    assert s == Stepping(min_steps=3, skip_below=1e-5)
    assert isinstance(serve.check_stepping({"dem_steps_per_strain": 20000}, Stepping()).k, float)
    for head, msg in [({"dem_steps_per_strain": -1.0}, "material.dem_steps_per_strain must be > 0, got -1"),
                      ({"min_dem_steps": 0}, "material.min_dem_steps must be an integer >= 1, got 0"),
                      ({"max_relax_steps": 1.5}, "material.max_relax_steps must be an integer >= 0, got 1.5"),
                      ({"max_unbalanced": "x"}, "material.max_unbalanced must be a number, got 'x'"),
                      ({"skip_below": float("nan")}, "material.skip_strain_change must be finite, got nan"),
                      ({"skip_below": 10 ** 400}, "material.skip_strain_change must be finite"),
                      ({"probe_strain": 0.1}, "material.probe_strain must be <= 0.05, got 0.1"),
                      ({"tangent_refresh": "often"}, "material.tangent_refresh must be one of 'trial', 'step', "
                                                     "got 'often'")]:
        with pytest.raises(RequestError) as err:
            serve.check_stepping(head, Stepping())
        assert str(err.value).startswith(msg), err.value
    with pytest.raises(RequestError, match=r"'dstrain' must be a float array of shape \(2, 3\), got \(2, 6\)"):
        serve.check_trial({"dstrain": np.zeros((2, 6))}, 2, 3, 1e5)
    de, active, rate = serve.check_trial({"dstrain": np.zeros((2, 3)), "active": np.array([1, 0], np.uint8)}, 2, 3, 1e5)
    assert active.tolist() == [True, False] and rate is None
