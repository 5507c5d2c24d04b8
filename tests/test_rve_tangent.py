"""The tangent is eq. (1) of the paper, in our Mandel notation (YADE in-process)."""
import numpy as np
import pytest

dem = pytest.importorskip("yade_scripts.dem")
O = dem.O


def loaded(path, strain=None):
    O.load(path)
    if strain is not None:
        dem.apply_strain(np.asarray(strain), 1e5, 2)
        dem.run_steps(200)
    return dem.contact_arrays()


def test_yade_tangent_is_eq1_once_contacts_carry_shear(rve100):
    c = loaded(rve100, [0.0, -5e-4, 2e-4])
    assert np.all(np.linalg.norm(c["ft"], axis=1) > 0)
    s, t = dem.stress_and_tangent_yade()
    ref = dem.tangent_eq1(c, dem.volume())
    np.testing.assert_allclose(t, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    np.testing.assert_allclose(t, t.T, rtol=1e-12)  # major symmetry
    # Love stress from the same contact list: sigma = 1/V sum d (x) f, f = fn n + ft
    f = c["fn"][:, None] * c["normal"] + c["ft"]
    sig = np.einsum("ci,cj->ij", c["branch"], f) / dem.volume()
    sig = 0.5 * (sig + sig.T)
    np.testing.assert_allclose(s, [-sig[0, 0], -sig[1, 1], -np.sqrt(2) * sig[0, 1]], rtol=1e-8)


def test_after_frictionless_consolidation_yade_drops_kt_and_the_worker_uses_eq1(rve100):
    """Documented departure: a contact without shear force contributes no k_t in YADE."""
    c = loaded(rve100)
    assert np.all(np.linalg.norm(c["ft"], axis=1) == 0)
    _, t = dem.stress_and_tangent_yade()
    no_kt = dict(c, kt=np.zeros_like(c["kt"]))
    np.testing.assert_allclose(t, dem.tangent_eq1(no_kt, dem.volume()), rtol=1e-10, atol=1.0)
    full = dem.tangent_eq1(c, dem.volume())
    assert full[2, 2] > 1.5 * t[2, 2]


def affine_stress_change(de):
    """Move every disk with the cell (mass x 1e12: no relaxation) by de; return the stress change."""
    for b in O.bodies:
        b.state.mass *= 1e12
        b.state.inertia = b.state.inertia * 1e12
    s0 = dem.stress()
    dem.apply_strain(np.asarray(de), 1e5, 200)
    O.step()  # forces at the final configuration
    return dem.stress() - s0


def test_affine_probe_matches_eq1(rve100):
    loaded(rve100, [0.0, -5e-4, 0.0])
    for b in O.bodies:
        b.state.vel = dem.Vector3.Zero
        b.state.angVel = dem.Vector3.Zero
    snapshot = O.sceneToString()
    D = dem.tangent_eq1(dem.contact_arrays(), dem.volume())
    drift = affine_stress_change([0.0, 0.0, 0.0])  # residual non-equilibrium, subtracted below
    for de in ([1e-6, -2e-6, 5e-7], [0.0, 0.0, 2e-6], [2e-6, 0.0, 0.0], [0.0, -2e-6, 0.0]):
        O.stringToScene(snapshot)
        ds = affine_stress_change(de) - drift
        expect = D @ np.array(de)
        assert np.linalg.norm(ds - expect) < 0.02 * np.linalg.norm(expect), (de, ds, expect)
        O.stringToScene(snapshot)


def test_mandel_conversion_round_trip():
    from multiscale.tensors import mandel_to_tensor, tensor_to_mandel
    v = np.array([[1.0, -2.0, 3.0]])
    np.testing.assert_allclose(tensor_to_mandel(mandel_to_tensor(v)), v)
    m = dem.mandel_to_matrix3(v[0])
    np.testing.assert_allclose(dem.sym_to_mandel(m), v[0])
