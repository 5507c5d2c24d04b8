"""The 3D DEM kernel (yade_scripts.dem3d) and a 3D RVE in the worker: the Love stress and eq. (1)
against an independent evaluation, the 3D recipe's packing, the RVE set and RveMaterial in 3D."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import ROOT, in_fresh_process
from multiscale import cases
from rve_options import checked_rve_material

STEP3 = np.array([0.0, -1e-3, 0.0, 0.0, 0.0, 0.0])
MANDEL3 = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


def independent_stress_and_tangent(O):
    """The Love stress and eq. (1) read from YADE's bodies and interactions contact by contact,
    with the tangent plane spanned by two unit vectors (kt (t1 t1 + t2 t2) = kt (delta - n n)) and
    the Mandel entries written out: nothing of dem3d or multiscale.tensors."""
    vol = O.cell.volume
    h = np.array([[O.cell.hSize[i, j] for j in range(3)] for i in range(3)])
    sig, D = np.zeros((3, 3)), np.zeros((3, 3, 3, 3))
    for i in O.interactions:
        if not i.isReal:
            continue
        x1, x2 = (np.array(list(O.bodies[k].state.pos)) for k in (i.id1, i.id2))
        d = x2 + h @ np.array(list(i.cellDist), dtype=float) - x1
        n = np.array(list(i.geom.normal))
        f = np.array(list(i.phys.normalForce)) + np.array(list(i.phys.shearForce))
        sig -= np.outer(f, d) / vol
        t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        for a in range(3):
            for b in range(3):
                for c in range(3):
                    for e in range(3):
                        D[a, b, c, e] += (i.phys.kn * n[a] * d[b] * n[c] * d[e]
                                          + i.phys.ks * (t1[a] * t1[c] + t2[a] * t2[c]) * d[b] * d[e]) / vol
    sig = 0.5 * (sig + sig.T)
    w = [1.0 if a == b else np.sqrt(2) for a, b in MANDEL3]
    stress = np.array([w[k] * sig[a, b] for k, (a, b) in enumerate(MANDEL3)])
    tangent = np.empty((6, 6))
    for r, (a, b) in enumerate(MANDEL3):
        for s, (c, e) in enumerate(MANDEL3):
            sym = 0.25 * (D[a, b, c, e] + D[b, a, c, e] + D[a, b, e, c] + D[b, a, e, c])
            tangent[r, s] = w[r] * w[s] * sym
    return stress, tangent


@in_fresh_process
def test_love_stress_and_eq1_in_3d_against_an_independent_evaluation(rve3d):
    from yade_scripts import dem3d
    O = dem3d.O
    O.load(rve3d)
    assert dem3d.packing_dim() == 3 and dem3d.contact_model() == "plain"
    dem3d.apply_strain(np.array([2e-4, -5e-4, 1e-4, 2e-4, -1e-4, 3e-4]), 1e5, 2)
    dem3d.run_steps(100)
    c = dem3d.contact_arrays()
    assert np.all(np.linalg.norm(c["ft"], axis=1) > 0)  # every contact carries shear: YADE keeps k_t
    ref_s, ref_t = independent_stress_and_tangent(O)
    s, t = dem3d.stress_and_tangent()  # the worker's answer
    scale = np.abs(ref_t).max()
    np.testing.assert_allclose(t, ref_t, rtol=1e-10, atol=1e-10 * scale)
    np.testing.assert_allclose(t, t.T, rtol=1e-12, atol=1e-12 * scale)  # major symmetry
    assert np.all(np.linalg.eigvalsh(t) > 0)
    np.testing.assert_allclose(s, ref_s, rtol=1e-10, atol=1e-10 * np.abs(ref_s).max())
    np.testing.assert_array_equal(dem3d.stress(), s)
    # documented departure: YADE's 3D tangent keeps k_t along the shear force t = ft/|ft| alone
    ys, yt = dem3d.stress_and_tangent_yade()
    np.testing.assert_array_equal(ys, s)
    t_dir = c["ft"] / np.linalg.norm(c["ft"], axis=1)[:, None]
    no_cross = np.einsum("c,ci,ck->cik", c["kt"], t_dir, t_dir)  # kt t t in place of kt (delta - n n)
    along = np.einsum("c,ci,ck,cj,cl->ijkl", c["kn"], c["normal"], c["normal"], c["branch"], c["branch"])
    along = (along + np.einsum("cik,cj,cl->ijkl", no_cross, c["branch"], c["branch"])) / dem3d.volume()
    from multiscale.tensors import tensor4_to_mandel
    along = tensor4_to_mandel(0.25 * (along + along.transpose(1, 0, 2, 3) + along.transpose(0, 1, 3, 2)
                                      + along.transpose(1, 0, 3, 2)))
    np.testing.assert_allclose(yt, along, rtol=1e-10, atol=1e-10 * scale)
    assert np.all(np.diagonal(yt) < 0.95 * np.diagonal(t))
    # the Coulomb limit holds and the fabric has trace 1
    assert np.all(np.linalg.norm(c["ft"], axis=1) <= c["fn"] * c["tan_phi"] * (1 + 1e-9))
    np.testing.assert_allclose(dem3d.fabric_mandel()[:3].sum(), 1.0, rtol=1e-12)


@in_fresh_process
def test_the_3d_recipe_consolidates_spheres_to_the_pressure(rve3d):
    import json
    from yade_scripts import dem3d
    meta = json.load(open(rve3d + ".json"))
    p = meta["parameters"]
    assert p["dim"] == 3 and "thickness" not in p and p["particles"] == 200
    dem3d.O.load(rve3d)
    s = dem3d.stress()
    np.testing.assert_allclose(s[:3], -p["pressure"], rtol=p["consolidation_tolerance"])
    np.testing.assert_allclose(meta["mean_stress"], s[:3].mean(), rtol=1e-12)
    assert meta["void_ratio"] == dem3d.void_ratio() and 0.4 < meta["void_ratio"] < 0.8
    assert all(b.state.blockedDOFs == "" for b in dem3d.O.bodies)
    assert dem3d.O.dt <= meta["stable_timestep"] == dem3d.stable_timestep()
    assert meta["coordination"] == dem3d.coordination()[0] > 4


def test_the_recipe_takes_a_dimension_and_refuses_a_thickness_in_3d():
    assert cases.recipe({}).dim == 2 and cases.recipe({"dim": 3}).dim == 3
    with pytest.raises(cases.CaseError, match=r"rve.dim must be .*<= 3"):
        cases.recipe({"dim": 4})
    with pytest.raises(cases.CaseError, match="rve.thickness is a 2D parameter"):
        cases.recipe({"dim": 3, "thickness": 0.1})


@in_fresh_process
def test_an_rve_set_steps_3d_packings_with_the_3d_kernel(rve3d, rve60):
    from yade_scripts import dem3d, trial
    from yade_scripts.rves import RequestError, RveSet, Stepping
    rves = RveSet(run_in_copy=trial.forked)
    load = rves.load([rve3d, rve3d], Stepping(probe=1e-4))
    assert load["dim"].tolist() == [3, 3] and rves.size == 6 and rves.kernel is dem3d
    assert load["stress"].shape == (2, 6) and load["tangent"].shape == (2, 6, 6)
    _, out, _ = rves.trial(np.tile(STEP3, (2, 1)))
    assert out["dem_steps"].tolist() == [101 + 7 * 11] * 2  # a zero probe and six along the axes
    # the probes ran in copies: the stress is that of the increment alone, on a plain scene
    dem3d.O.switchToScene(dem3d.O.addScene())
    dem3d.O.load(rve3d)
    dem3d.apply_strain(STEP3, 1e5, 2)
    np.testing.assert_array_equal(out["stress"][0], dem3d.stress())
    t = out["tangent"][0]
    assert t[1, 1] > 0 and np.all(np.isfinite(t))
    state = rves.state()
    assert state["fabric"].shape == (2, 6) and 0.4 < state["void_ratio"][0] < 0.8
    with pytest.raises(RequestError, match=r"mix dimensions \[2, 3\]"):
        RveSet().load([rve3d, rve60], Stepping())


def test_a_3d_rve_runs_through_rvematerial_trials_rollback_and_commit(rve3d):
    with checked_rve_material(rve3d, 3, workers=1) as pool:
        assert pool.dim == 3 and pool.strain_size == 6 and pool.tangent.shape == (3, 6, 6)
        de = np.tile(STEP3, (3, 1))
        s1, t1 = pool.evaluate(de)
        s2, _ = pool.evaluate(de * 0.5)
        s3, t3 = pool.evaluate(de)
        assert np.array_equal(s1, s3) and np.array_equal(t1, t3)  # rollback is exact
        assert not np.allclose(s1, s2)
        pool.commit()
        np.testing.assert_array_equal(pool.stress, s1)
        s4, _ = pool.evaluate(de)
        pool.commit()
        assert pool.diagnostics["dem_steps"].tolist() == [101, 101, 101]
        micro = pool.micro_state()
        assert micro["fabric"].shape == (3, 6)
    # the same two increments applied in one process, without any rollback machinery
    code = textwrap.dedent(f"""
        import numpy as np
        from yade_scripts import dem3d
        dem3d.O.load({rve3d!r})
        for _ in range(2):
            dem3d.apply_strain(np.array({STEP3.tolist()}), 1e5, 2)
        print(*[float(x).hex() for x in dem3d.stress_and_tangent()[0]])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    np.testing.assert_array_equal(s4[0], np.array([float.fromhex(x) for x in out.split()]))


def test_a_3d_trial_that_tears_an_rve_leaves_it_loose_and_the_state_survives(rve3d):
    with checked_rve_material(rve3d, 2, workers=1, tangent="perturbation", probe_strain=1e-5) as pool:
        s0, _ = pool.evaluate(np.tile(STEP3, (2, 1)))
        pool.rollback()
        # pulled apart: no contact, no stress, loose (docs/loose.md), and no error
        s, _ = pool.evaluate(np.array([np.zeros(6), [0.05, 0.05, 0.05, 0.0, 0.0, 0.0]]))
        assert pool.diagnostics["contacts"][1] == 0 and pool.diagnostics["loose"].tolist() == [False, True]
        np.testing.assert_array_equal(s[1], np.zeros(6))
        pool.rollback()
        s1, t1 = pool.evaluate(np.tile(STEP3, (2, 1)))
        np.testing.assert_array_equal(s1, s0)
        assert t1.shape == (2, 6, 6) and pool.diagnostics["dem_steps"].tolist() == [101 + 7 * 3] * 2


@in_fresh_process
def test_the_triaxial_test_holds_both_lateral_stresses_and_summarizes_its_curve(rve3d, tmp_path):
    from yade_scripts import triaxial_test
    path, s = triaxial_test.run(rve3d, str(tmp_path), target=0.005, confining=1e5, every=0.001, log=lambda m: None)
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    # the axial strain recorded is 1 - h/h0 = 1 - exp(-sum of the increments): 0.005 is passed at the 6th
    assert rows.shape == (7, len(triaxial_test.COLUMNS)) and rows[-2, 0] < 0.005 <= rows[-1, 0]
    # sigma2 = sigma3 = confining, held by the control: its corrections use the elastic tangent, which
    # a yielding packing is softer than, so they leave the lateral stresses a few per cent above it
    # (docs/rve3d.md); without the control they would grow by tens of per cent with the axial stress
    np.testing.assert_allclose(rows[1:, 2:4], -1e5, rtol=0.05)
    assert np.all(-rows[1:, 1] > 1.5e5)  # loaded axially: sigma_1 well above sigma_3 from the first row
    again = triaxial_test.summarize(rows, 0.001)
    assert all(s[k] == v for k, v in again.items())
    phi = np.degrees(np.arcsin((-rows[:, 1] + rows[:, 2:4].mean(axis=1)) / (-rows[:, 1] - rows[:, 2:4].mean(axis=1))))
    assert s["phi_peak_deg"] == pytest.approx(phi.max(), rel=1e-12) and 0 < s["phi_peak_deg"] < 45
    with pytest.raises(cases.CaseError, match="element_test.confining must be > 0"):
        triaxial_test.run(rve3d, str(tmp_path), confining=-1.0)


def test_a_3d_rve_out_of_equilibrium_relaxes_then_is_refused(rve3d):
    from multiscale.material import MaterialError
    with checked_rve_material(rve3d, 1, workers=1, max_unbalanced=1e-9, max_relax_steps=20) as pool:
        with pytest.raises(MaterialError, match=r"not quasi-static .* 121 DEM steps, relaxation included"):
            pool.evaluate(STEP3[None])
        assert pool.diagnostics["unbalanced"][0] > 1e-9
