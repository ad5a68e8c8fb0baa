"""vservo.controllers.camera_angle: the paper 3R's estimates on their physical set.

The projected update is tangent to the set and Γ⁻¹-orthogonal to what it removes; the link
scales and depth parameters stay on their side of the bounds; the restoring term pulls an
estimate onto the set at its rate; the Lyapunov term the option adds vanishes when the
estimated link ratio is the true one and takes both signs otherwise; the loop's u̇ stays
exact with the option on; bad options are refused with the key named.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_indirect_ibvs import (
    PAPER_Q0,
    inputs,
    make_paper_controller,
    paper_camera,
    paper_reference,
    u_dot_by_directional_difference,
)

from vservo.controllers import ParameterError
from vservo.controllers.camera_angle import CameraAngleSet, camera_angle_coordinates
from vservo.model.robot import Robot

GAMMA = np.diag([0.6, 0.6, 0.2, 0.2])  # the paper's Γ⊥: anisotropic on purpose
PRIOR = np.array([-5.67, -4.35, 9.82, 7.53])
PRIOR_Z = np.array([0.027, 0.021])


def on_set(phi: float, m2: float, m3: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([c * m2, c * m3, s * m2, s * m3])


def tangent_basis(a: np.ndarray) -> np.ndarray:
    c, s, m2, m3 = camera_angle_coordinates(a)
    return np.array([[-s * m2, c, 0.0], [-s * m3, 0.0, c], [c * m2, s, 0.0], [c * m3, 0.0, s]])


@pytest.fixture(scope="module")
def paper_robot() -> Robot:
    return Robot.load("paper_3r")


def test_coordinates_are_exact_on_the_set():
    rng = np.random.default_rng(0)
    for _ in range(50):
        phi, m2, m3 = rng.uniform(-math.pi, math.pi), *rng.uniform(0.5, 20.0, 2)
        c, s, got2, got3 = camera_angle_coordinates(on_set(phi, m2, m3))
        assert math.atan2(s, c) == pytest.approx(phi, abs=1e-12)
        assert (got2, got3) == pytest.approx((m2, m3), rel=1e-12)


def test_the_update_is_tangent_and_removes_only_a_gamma_orthogonal_part():
    rng = np.random.default_rng(1)
    cas = CameraAngleSet(PRIOR, PRIOR_Z, GAMMA, min_fraction=0.1, restoring_rate=0.0)
    for _ in range(50):
        a = on_set(rng.uniform(-math.pi, math.pi), *rng.uniform(3.0, 20.0, 2))
        g = rng.normal(0.0, 5.0, 4)
        Pg, phi = cas.project_perp(a, g)
        # tangent: det [[a1, a2], [a3, a4]] stays 0 to first order along Pg
        assert a[0] * Pg[3] + a[3] * Pg[0] - a[1] * Pg[2] - a[2] * Pg[1] == pytest.approx(
            0.0, abs=1e-9 * np.abs(g).max() * np.abs(a).max()
        )
        T = tangent_basis(a)
        removed = np.linalg.solve(GAMMA, g - Pg)
        np.testing.assert_allclose(T.T @ removed, 0.0, atol=1e-9 * np.abs(g).max() * 20)
        assert math.degrees(phi) == pytest.approx(math.degrees(math.atan2(a[2], a[0])), abs=1e-9)
        # the estimate itself is tangent (a cone): â ⊥_Γ⁻¹ (Pg − g)
        assert a @ removed == pytest.approx(0.0, abs=1e-9 * np.abs(g).max() * 20)


def test_link_scales_and_depth_parameters_stay_above_their_bounds():
    cas = CameraAngleSet(PRIOR, PRIOR_Z, GAMMA, min_fraction=0.5, restoring_rate=0.0)
    lo2, lo3 = cas.scale_bounds
    assert (lo2, lo3) == pytest.approx((0.5 * np.hypot(-5.67, 9.82), 0.5 * np.hypot(-4.35, 7.53)))
    for m2, m3 in ((lo2, 9.0), (12.0, lo3), (lo2, lo3)):
        a = on_set(2.0, m2, m3)
        shrink = -(on_set(2.0, 1.0, 0.0) + on_set(2.0, 0.0, 1.0)) + on_set(2.6, 0.3, 0.3)
        Pg, _ = cas.project_perp(a, 10.0 * shrink)
        h = 1e-7
        _, _, n2, n3 = camera_angle_coordinates(a + h * Pg)
        for at_bound, before, after in ((m2 == lo2, m2, n2), (m3 == lo3, m3, n3)):
            if at_bound:
                assert after >= before - 1e-12
        _, _, f2, f3 = camera_angle_coordinates(a + h * cas.project_perp(a, -10.0 * shrink)[0])
        assert f2 > m2 or f3 > m3  # growing is never blocked
    a_z = cas.z_bounds.copy()
    np.testing.assert_array_equal(cas.project_z(a_z, np.array([-1.0, 2.0])), [0.0, 2.0])
    np.testing.assert_array_equal(cas.project_z(a_z + 1e-3, np.array([-1.0, -2.0])), [-1.0, -2.0])


def test_a_negative_depth_prior_is_held_below_zero():
    cas = CameraAngleSet(PRIOR, -PRIOR_Z, GAMMA, min_fraction=0.5)
    np.testing.assert_array_equal(cas.project_z(-cas.z_bounds, np.array([1.0, -1.0])), [0.0, -1.0])


def test_the_restoring_term_pulls_an_estimate_onto_the_set_at_its_rate():
    k = 50.0
    cas = CameraAngleSet(PRIOR, PRIOR_Z, GAMMA, restoring_rate=k)
    a = PRIOR + np.array([0.3, -0.2, 0.1, 0.4])

    def off_set(a):  # the smaller singular value of [[a1, a2], [a3, a4]]
        return np.linalg.svd(a.reshape(2, 2), compute_uv=False)[1]

    start, h = off_set(a), 1e-4
    for _ in range(200):  # 20 ms of ȧ = P(0)
        a = a + h * cas.project_perp(a, np.zeros(4))[0]
    assert off_set(a) == pytest.approx(start * math.exp(-k * 0.02), rel=0.02)


def test_the_lyapunov_term_vanishes_with_the_true_link_ratio_and_not_otherwise():
    """The option adds ã⊥ᵀΓ⁻¹(Pg − g) = −a⊥ᵀΓ⁻¹(Pg − g) to V̇ (module docs)."""
    rng = np.random.default_rng(2)
    cas = CameraAngleSet(PRIOR, PRIOR_Z, GAMMA, min_fraction=0.1, restoring_rate=0.0)
    truth = on_set(0.0, 15.127, 15.127)
    signs = set()
    for _ in range(60):
        g = rng.normal(0.0, 5.0, 4)
        same_ratio = on_set(rng.uniform(-math.pi, math.pi), *(rng.uniform(5.0, 20.0) * np.ones(2)))
        Pg, _ = cas.project_perp(same_ratio, g)
        term = (same_ratio - truth) @ np.linalg.solve(GAMMA, Pg - g)
        assert term == pytest.approx(0.0, abs=1e-9 * np.abs(g).max() * 400)
        other = on_set(rng.uniform(-math.pi, math.pi), *rng.uniform(5.0, 20.0, 2))
        Pg, _ = cas.project_perp(other, g)
        signs.add(np.sign((other - truth) @ np.linalg.solve(GAMMA, Pg - g)))
    assert signs == {-1.0, 1.0}  # no sign: the paper's proof does not cover this case


def test_u_dot_stays_exact_with_the_option(paper_robot):
    rng = np.random.default_rng(3)
    camera, reference = paper_camera(), paper_reference()
    ctrl = make_paper_controller(paper_robot, structure={"type": "camera_angle"})
    q = PAPER_Q0 + np.array([0.1, 0.05, -0.1])
    v = 0.4 * rng.standard_normal(3)
    x = np.concatenate([[205.0, 3.0], PRIOR + np.array([0.2, 0.0, -0.1, 0.3]), PRIOR_Z])
    t = 0.37
    ref, _, diag = ctrl.compute(t, x, inputs(paper_robot, camera, reference, t, q, v))
    assert diag["camera_angle"] == pytest.approx(120.0, abs=2.0)
    fd = u_dot_by_directional_difference(ctrl, paper_robot, camera, reference, t, x, q, v)
    np.testing.assert_allclose(ref.u_dot, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


@pytest.mark.parametrize(
    ("structure", "match"),
    [
        ({"type": "camera_angle", "min_fraction": 0.0}, "min_fraction must be in"),
        ({"type": "camera_angle", "min_fraction": 1.5}, "min_fraction must be in"),
        ({"type": "camera_angle", "restoring_rate": -1.0}, "restoring_rate must be"),
        ({"type": "camera_angle", "fraction": 0.5}, r"unknown key\(s\) \['fraction'\]"),
        ({"type": "rotation"}, "expected {type: camera_angle"),
        ("camera_angle", "expected {type: camera_angle"),
    ],
)
def test_bad_options_are_refused_naming_the_key(paper_robot, structure, match):
    with pytest.raises(ParameterError, match=match) as err:
        make_paper_controller(paper_robot, structure=structure)
    assert "structure" in str(err.value)


def test_the_option_needs_the_paper_parameterization_and_a_usable_prior(paper_robot):
    with pytest.raises(ParameterError, match="needs parameterization paper_3r, not CameraOnly"):
        make_paper_controller(
            paper_robot,
            parameterization="camera_only",
            a_perp0=np.ones(6),
            a_z0=np.ones(3),
            gamma_perp=1.0,
            gamma_z=1e-6,
            bounds_perp=None,
            bounds_z=None,
            structure={"type": "camera_angle"},
        )
    with pytest.raises(ParameterError, match="a_z0 without zeros"):
        make_paper_controller(paper_robot, a_z0=[0.027, 0.0], structure={"type": "camera_angle"})
    with pytest.raises(ParameterError, match="both link scales positive"):
        make_paper_controller(
            paper_robot, a_perp0=on_set(1.0, 5.0, -3.0), structure={"type": "camera_angle"}
        )
