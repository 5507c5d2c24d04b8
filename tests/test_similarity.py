"""Points with the same history share one DEM run (material.similarity): the grid, the state
transfer between workers, and runs through the command line that are the same on one or two
workers, resume bitwise and survive a killed worker, reactivate points and say which are active."""
import os
import signal

import h5py
import numpy as np
import pytest

from conftest import in_fresh_process
from multiscale import similarity
from test_multiscale_yade import rows, run_cli, same_history

CASE = """
[problem]
type = "biaxial"
width = 0.05
height = 0.1
nx = 2
ny = 4
platens = "rough"
confining_pressure = 1e5
[loading]
increment = 1e-3
target = 0.006
[material]
type = "rve"
packing = "{packing}"
trial_mode = "continue"
similarity = 2e-4
workers = {workers}
[output]
fields_every = 0
checkpoint_every = 3
gauss_every = 1
"""


def test_groups_are_cells_of_one_origin_led_by_their_lowest_eligible_index():
    feats = np.array([[0.0], [0.1], [0.45], [0.55], [0.2], [0.3]])
    origin = np.array([0, 0, 0, 0, 1, 0])
    eligible = np.array([True, True, True, True, True, False])
    rep = similarity.groups(feats, origin, 0.5, eligible)
    # 0, 1, 2 share the cell [0, 0.5) and origin 0; 3 is over the boundary; 4 is another
    # origin; 5 is not eligible
    assert rep.tolist() == [0, 0, 0, 3, 4, -1]
    assert similarity.groups(feats, origin, 0.5, np.zeros(6, bool)).tolist() == [-1] * 6


def test_fewest_moves_take_the_dearest_share_down_and_move_little():
    from multiscale.workers import REBALANCE_GAIN, fewest_moves
    cost = np.array([5.0, 0.0, 4.0, 0.0, 3.0, 0.0, 1.0, 0.0])
    parts = [np.array([0, 2, 4, 6]), np.array([1, 3, 5, 7])]  # 13 against 0
    moves = fewest_moves(cost, parts)
    after = [set(p.tolist()) for p in parts]
    for i, a, b in moves:
        after[a].remove(i)
        after[b].add(i)
    loads = [cost[list(p)].sum() for p in after]
    assert max(loads) < (1 - REBALANCE_GAIN) * 13 and len(moves) <= 2 and all(after)
    assert fewest_moves(np.ones(8), parts) == []  # balanced already
    assert fewest_moves(cost, parts) == moves  # the same costs, the same moves
    # 1.6 against 1.3: their gap rounds to just above 0.3, so moving the 0.3 only swaps the two loads,
    # and moving it back swaps them again; it moves once, nothing else fits, and no move pays
    cost = np.array([0.3, 0.6, 0.7, 0.7, 0.6])

    def stuck(*_):
        raise TimeoutError("fewest_moves moves the same item back and forth")
    before = signal.signal(signal.SIGALRM, stuck)  # a regression loops for ever: fail instead
    signal.alarm(10)
    try:
        assert 1.6 - 1.3 > 0.3 and fewest_moves(cost, [np.array([0, 1, 2]), np.array([3, 4])]) == []
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, before)


def test_stress_counts_in_strain_units_of_the_initial_pressure_and_the_increment_weighted():
    strain = np.zeros((2, 3))
    stress = np.array([[-1e5, -1e5, 0.0], [-2e5, -2e5, 0.0]])
    increment = np.array([[1e-4, 0.0, 0.0], [2e-4, 0.0, 0.0]])
    p0 = similarity.initial_pressure(stress)
    f = similarity.features(strain, stress, p0, increment)
    np.testing.assert_allclose(f[:, 3:6], -similarity.STRESS_SCALE * np.array([[1, 1, 0], [1, 1, 0]]))
    np.testing.assert_allclose(f[:, 6:], similarity.INCREMENT_SCALE * increment)
    # points alike but strained apart by a tenth of a tolerance 1e-3 a step fall in cells of their own
    rep = similarity.groups(f, np.zeros(2, dtype=np.int64), similarity.COARSEN * 1e-3, np.ones(2, dtype=bool))
    assert list(rep) == [0, 1]


@in_fresh_process
def test_a_copied_packing_answers_as_its_source(rve60):
    """RVE 0's packing copied to RVEs 1 and 2 on the other worker: they carry its state and then
    answer one strain alike, bit for bit (both read the same bytes)."""
    from multiscale.rve import RveMaterial, copy_packings
    with RveMaterial(rve60, 4, workers=2) as m:
        de = np.tile([0.0, -1e-3, 0.0], (4, 1))
        m.evaluate(de * np.array([[2.0], [1.0], [1.0], [1.0]]))  # RVE 0 strained twice as far
        m.commit()
        assert m.group.where(0)[0] != m.group.where(1)[0]
        copy_packings(m, [0, 0], [1, 2])
        np.testing.assert_array_equal(m.stress[1], m.stress[0])
        stress, _ = m.evaluate(de)
        np.testing.assert_array_equal(stress[1], stress[2])
        assert not np.array_equal(stress[1], stress[3])  # RVE 3 has its own history
        with pytest.raises(RuntimeError, match="pending"):
            copy_packings(m, [0], [3])


@in_fresh_process
def test_points_tie_on_one_state_and_rate_only_after_a_step_and_part_past_the_tolerance(rve60):
    """No point is tied before the first step; points of one state strained alike are tied, one
    strained faster is not; a tied point strained away past the tolerance takes its associate's
    packing and runs its own DEM again."""
    from multiscale.adaptive import HOLD, Similarity
    from multiscale.rve import RveMaterial
    with RveMaterial(rve60, 4, workers=2) as rve:
        m = Similarity(rve, 2e-4, np.zeros(4, dtype=np.int64))
        assert m.active.all()
        de = np.tile([0.0, -1e-4, 0.0], (4, 1))
        m.evaluate(de * np.array([[1.0], [1.0], [1.0], [3.0]]))
        m.commit()
        assert list(m.associate) == [0, 0, 0, 3] and m.changes == (0, 2, 0)
        stress, _ = m.evaluate(de * np.array([[1.0], [1.0], [4.0], [3.0]]))  # point 2 drifts 3e-4
        np.testing.assert_allclose(stress[1], stress[0], rtol=1e-12)  # by its associate's answer
        m.commit()
        assert list(m.associate) == [0, 0, 2, 3] and m.changes[0] == 1 and m.hold[2] == HOLD
        np.testing.assert_array_equal(rve.stress[2], rve.stress[0])  # its associate's packing and stress


@pytest.fixture(scope="module")
def runs(tmp_path_factory, rve60):
    d = tmp_path_factory.mktemp("similarity")
    out = {}
    for w in (1, 2):
        case = d / f"w{w}.toml"
        case.write_text(CASE.format(packing=rve60, workers=w))
        r = run_cli(str(case), "--out", str(d / f"w{w}"))
        assert r.returncode == 0, r.stderr
        out[w] = (case, d / f"w{w}")
    return out


def test_one_or_two_workers_give_the_same_run(runs):
    same_history(runs[1][1], runs[2][1])


def test_points_are_tied_after_the_first_step_and_the_output_says_which(runs):
    _, out = runs[2]
    with h5py.File(out / "gauss.h5") as f:
        active = np.array([f[s]["active"][()] for s in sorted(f)])
        steps = np.array([f[s]["dem_steps"][()] for s in sorted(f)])
    assert active.shape == (6, 32) and active[0].all() and 0 < active[1:].mean() < 1
    assert np.all(steps[active == 0] == 0) and np.all(steps[active == 1] > 0)
    assert "points active" in (out / "run.log").read_text()
    # the platen stress still rises from the confinement, as a full run's does
    stress = [-float(r["platen_stress"]) for r in rows(out / "platen.csv")]
    assert stress[0] > 1.05e5 and stress[-1] > stress[0]


def test_resume_is_bitwise_with_the_association(runs, tmp_path):
    case, full = runs[2]
    part = tmp_path / "part"
    assert run_cli(str(case), "--out", str(part), "--set", "loading.target=0.003").returncode == 0
    r = run_cli(str(case), "--resume", str(part))
    assert r.returncode == 0, r.stderr
    same_history(full, part)


def test_a_killed_worker_costs_steps_and_the_run_is_bitwise_the_undisturbed_one(runs, tmp_path):
    """A worker killed in step 4: the run goes back to the checkpoint of step 3 with its
    association, and ends bitwise the undisturbed run."""
    import re
    import signal
    import subprocess
    import sys
    from conftest import ROOT
    from test_multiscale_yade import _wait_for_step
    case, full = runs[2]
    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-m", "multiscale", "run", str(case), "--out", str(part)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_step(proc, part, 4)
        groups = [int(g) for g in re.findall(r"process groups ([\d ]+)", (part / "run.log").read_text())[-1].split()]
        os.killpg(groups[1], signal.SIGKILL)
        assert proc.wait(300) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "starting the RVE workers afresh and repeating the run from" in (part / "run.log").read_text()
    same_history(full, part)


def test_active_points_dealt_by_cost_each_step_move_packings_and_resume_bitwise(tmp_path, rve60):
    case = tmp_path / "balanced.toml"
    # a tolerance at which more points than the mirror images are tied, unevenly over the workers
    case.write_text(CASE.format(packing=rve60, workers=2).replace("[output]", "rebalance = true\n[output]")
                    .replace("similarity = 2e-4", "similarity = 2e-3"))
    full, part = tmp_path / "full", tmp_path / "part"
    assert run_cli(str(case), "--out", str(full)).returncode == 0
    import re
    moved = [int(n) for n in re.findall(r"(\d+) moved between workers", (full / "run.log").read_text())]
    assert sum(moved) > 0
    assert run_cli(str(case), "--out", str(part), "--set", "loading.target=0.003").returncode == 0
    r = run_cli(str(case), "--resume", str(part))
    assert r.returncode == 0, r.stderr
    same_history(full, part)
