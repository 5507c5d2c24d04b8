"""The one tensor notation: Mandel round trips in 2D and 3D, work conjugacy, YADE's Voigt
tangent, invariants; and the footing's closed forms (Prandtl's N_q and mechanism)."""
import math

import numpy as np
import pytest

from multiscale import analysis, tensors


@pytest.mark.parametrize("dim", [2, 3])
def test_mandel_round_trip_and_work(dim):
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(5, dim, dim)), rng.normal(size=(5, dim, dim))
    a, b = a + a.transpose(0, 2, 1), b + b.transpose(0, 2, 1)
    va, vb = tensors.tensor_to_mandel(a), tensors.tensor_to_mandel(b)
    assert va.shape == (5, tensors.mandel_size(dim))
    np.testing.assert_allclose(tensors.mandel_to_tensor(va), a, rtol=1e-14)
    # the dot product of Mandel vectors is the double contraction a : b
    np.testing.assert_allclose(np.einsum("ni,ni->n", va, vb), np.einsum("nij,nij->n", a, b), rtol=1e-12)


def test_voigt_tangent_of_yade():
    """A Matrix6 of plain components with only the upper triangle filled, as YADE gives it."""
    c = np.zeros((6, 6))
    c[0, 0], c[1, 1], c[0, 1], c[5, 5], c[0, 5] = 10.0, 20.0, 3.0, 4.0, 1.0
    m = tensors.voigt6_to_mandel(c)
    s2 = math.sqrt(2)
    np.testing.assert_allclose(m, [[10, 3, s2], [3, 20, 0], [s2, 0, 8]])


def test_invariants():
    s = np.array([[-300.0, -100.0, 0.0]])  # sigma_1 = -300, sigma_3 = -100 (compression)
    p, q = tensors.mean_and_deviatoric(s)
    assert p[0] == pytest.approx(-200) and q[0] == pytest.approx(100)
    assert tensors.stress_ratio(s)[0] == pytest.approx(0.5)  # sin 30 deg
    g = 0.01
    assert tensors.shear_strain(np.array([[g, -g, 0.0]]))[0] == pytest.approx(2 * g)
    assert tensors.largest_component(np.array([0.0, 1e-3, math.sqrt(2) * 2e-3])) == pytest.approx(2e-3)


def test_prandtl_closed_forms():
    assert analysis.bearing_factor_nq(0.0) == pytest.approx(1.0)
    assert analysis.bearing_factor_nq(30.0) == pytest.approx(18.401, rel=1e-4)  # the textbook value
    assert analysis.friction_angle(-300e3, -100e3) == pytest.approx(30.0)
    phi, b = 30.0, 0.5
    m = analysis.prandtl_mechanism(b, phi)
    apex, spiral_end, surface = m["outline"][0], m["outline"][-2], m["outline"][-1]
    assert apex == pytest.approx([0.0, -b * math.tan(math.radians(45 + phi / 2))])
    r0, r1 = np.hypot(*(apex - [b, 0])), np.hypot(*(spiral_end - [b, 0]))
    assert r1 / r0 == pytest.approx(math.exp(math.pi / 2 * math.tan(math.radians(phi))))
    # the passive wedge leaves the spiral at 45 - phi/2 below the horizontal and meets the surface
    assert math.degrees(math.atan2(-spiral_end[1], surface[0] - spiral_end[0])) == pytest.approx(45 - phi / 2)
    assert surface[1] == 0.0


def test_fourth_order_tensor_to_mandel_is_the_isotropic_matrix():
    from multiscale.material import isotropic_tangent
    lam, mu = 2.0, 3.0
    eye = np.eye(2)
    d4 = (lam * np.einsum("ij,kl->ijkl", eye, eye)
          + mu * (np.einsum("ik,jl->ijkl", eye, eye) + np.einsum("il,jk->ijkl", eye, eye)))
    young, poisson = mu * (3 * lam + 2 * mu) / (lam + mu), lam / (2 * (lam + mu))
    # plane strain with these Lame constants
    np.testing.assert_allclose(tensors.tensor4_to_mandel(d4), isotropic_tangent(young, poisson), rtol=1e-12)
