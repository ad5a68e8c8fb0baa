"""vservo._kernels: the compiled kernels agree with the Python reference to 1e-9.

The reference (``IndirectAdaptiveIBVS.compute_reference``) is the paper's equations in plain
numpy; the kernel is what runs when the extension is built. Each case draws random states and
inputs, including ones where a norm projection is active, for the 3R (n = 3, inverse) and the
UR5 (n = 6, pseudo-inverse), both a_z laws, both area-rate sources and both projection forms.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import vservo
from vservo.controllers import ControllerContext, IndirectAdaptiveIBVS, SingularJacobianError
from vservo.controllers.base import FeatureInput
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.kernels import LIMITS, compiled, fits
from vservo.model.kinematic_regressors import CameraOnly, Paper3R, make_kinematic_regressor
from vservo.model.robot import Robot

kernels = pytest.importorskip("vservo._kernels", reason="the compiled kernels are not built")
# every test here compares the kernel path with the Python one: none without the kernels
pytestmark = pytest.mark.skipif(
    compiled is None, reason="the kernels are switched off (VSERVO_KERNELS=0)"
)

ROBOTS = {"paper_3r": ("paper_3r", {"type": "paper_3r"}), "ur5": ("ur5", "camera_only")}


def _controller(robot_name, az_law, area_rate, projection, bounds, safeguard=None):
    source, parameterization = ROBOTS[robot_name]
    robot = Robot.load(source)
    reg = make_kinematic_regressor(parameterization, robot)
    p, q = reg.n_perp, reg.n_z
    rng = np.random.default_rng(3)
    ctrl = IndirectAdaptiveIBVS(
        rng.uniform(1.0, 3.0, p),
        rng.uniform(0.02, 0.05, q),
        reg,
        p_xyo0=[200.0, -10.0],
        K_k=[[2.0, 0.3, 0.0], [0.3, 2.5, 0.0], [0.0, 0.0, 1.5]] if az_law == "corrected" else 2.0,
        K_o=[[4.0, -0.5], [-0.5, 3.0]],
        gamma_perp=np.diag(rng.uniform(0.1, 1.0, p)),
        gamma_z=np.diag(rng.uniform(1e-6, 1e-5, q)),
        bounds_perp=bounds[0],
        bounds_z=bounds[1],
        projection=projection,
        az_law=az_law,
        principal_point=[3.0, -2.0],
        area_rate=area_rate,
        safeguard=safeguard,
    )
    ctrl.configure(ControllerContext(robot))
    return ctrl, robot


def _inputs(ctrl, robot, rng):
    n = robot.n
    p = ctrl.regressor_.n_perp
    x = np.concatenate(
        [
            rng.uniform(-50, 250, 2),
            rng.uniform(0.5, 4.0, p) * rng.choice([-1.0, 1.0], p),
            rng.uniform(0.01, 0.06, ctrl.regressor_.n_z),
        ]
    )
    inp = FeatureInput.sphere(
        rng.uniform(-1.5, 1.5, n),
        rng.normal(0.0, 0.5, n),
        rng.uniform(-100, 250, 2),
        float(rng.uniform(50, 150)),
        float(rng.normal(0.0, 5.0)),
        np.array([*rng.uniform(-100, 250, 2), rng.uniform(50, 150)]),
        rng.normal(0.0, 20.0, 3),
        rng.normal(0.0, 20.0, 3),
    )
    return x, inp


CASES = list(
    itertools.product(
        ROBOTS, ("corrected", "printed"), ("measured", "model"), ("euclidean", "gamma")
    )
)


@pytest.mark.parametrize(("robot_name", "az_law", "area_rate", "projection"), CASES)
def test_the_indirect_ibvs_kernel_is_the_reference(robot_name, az_law, area_rate, projection):
    # tight bounds around the drawn norms so that both projections act in many draws
    ctrl, robot = _controller(robot_name, az_law, area_rate, projection, ([2.0, 4.0], [0.03, 0.06]))
    assert ctrl.kernel_ is not None
    rng = np.random.default_rng(11)
    active = set()
    for _ in range(40):
        x, inp = _inputs(ctrl, robot, rng)
        try:
            ref, x_dot, diag = ctrl.compute_reference(0.5, x, inp)
        except SingularJacobianError:
            with pytest.raises(SingularJacobianError):
                ctrl.compute(0.5, x, inp)
            continue
        fast, fast_dot, fast_diag = ctrl.compute(0.5, x, inp)
        for got, want in ((fast.u, ref.u), (fast.u_dot, ref.u_dot), (fast_dot, x_dot)):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        np.testing.assert_allclose(fast_diag["e_o"], diag["e_o"], rtol=1e-12)
        assert fast_diag["jacobian_ratio"] == pytest.approx(diag["jacobian_ratio"], rel=1e-9)
        for key in ("projection_perp", "projection_z"):
            assert fast_diag[key] == diag[key]
            active.add((key, diag[key]))
    assert {("projection_perp", 1), ("projection_z", 1)} <= active  # the projections were hit


def test_a_singular_estimate_stops_in_both_paths_with_the_same_message():
    ctrl, robot = _controller("paper_3r", "corrected", "measured", "euclidean", (None, None))
    x, inp = _inputs(ctrl, robot, np.random.default_rng(0))
    x[2:] = 0.0  # Ĵ* = 0
    messages = []
    for compute in (ctrl.compute, ctrl.compute_reference):
        with pytest.raises(SingularJacobianError) as info:
            compute(1.25, x, inp)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
    assert "singular at t = 1.2500 s" in messages[0]


@pytest.mark.parametrize("robot_name", list(ROBOTS))
def test_the_damped_inverse_kernel_is_the_reference(robot_name):
    damped = {"type": "damped", "lambda": [20.0, 30.0, 50.0]}
    ctrl, robot = _controller(
        robot_name, "corrected", "measured", "euclidean", ([2.0, 4.0], [0.03, 0.06]), damped
    )
    assert ctrl.kernel_ is not None
    rng = np.random.default_rng(12)
    for _ in range(30):
        x, inp = _inputs(ctrl, robot, rng)
        ref, x_dot, diag = ctrl.compute_reference(0.5, x, inp)
        fast, fast_dot, fast_diag = ctrl.compute(0.5, x, inp)
        for got, want in ((fast.u, ref.u), (fast.u_dot, ref.u_dot), (fast_dot, x_dot)):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        assert fast_diag["jacobian_ratio"] == pytest.approx(diag["jacobian_ratio"], rel=1e-9)


@pytest.mark.parametrize(
    ("robot_name", "option"),
    [
        ("ur5", {"nullspace": {"type": "joint_centering", "gain": 1.0}}),
        ("paper_3r", {"safeguard": {"type": "hadamard", "min_ratio": 0.1}}),
    ],
)
def test_options_outside_the_kernel_run_the_reference(robot_name, option):
    source, parameterization = ROBOTS[robot_name]
    robot = Robot.load(source)
    reg = make_kinematic_regressor(parameterization, robot)
    ctrl = IndirectAdaptiveIBVS(
        np.ones(reg.n_perp), np.full(reg.n_z, 0.03), reg, p_xyo0=[210.0, 0.0], **option
    )
    ctrl.configure(ControllerContext(robot))
    assert ctrl.kernel_ is None


@pytest.mark.parametrize("placement", ["above", "below"])
def test_the_paper_3r_tensor_kernel_is_the_reference(placement):
    reg = make_kinematic_regressor(
        {"type": "paper_3r", "placement": placement}, Robot.load("paper_3r")
    )
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.normal(0.0, 2.0, 3)
        for got, want in zip(reg.tensors(q, v), reg.tensors_reference(q, v), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)


def test_the_sum_of_sines_kernel_is_the_reference():
    from vservo.model.reference import SumOfSines

    ref = SumOfSines(
        [210.0, -60.0, 95.0],
        [[30.0, 30.0, 3.0], [30.0, 0.0, 0.0]],
        [[0.628, 0.628, 0.1], [0.942, 0.3, 0.0]],
        [[0.0, 1.6, 0.0], [0.2, 0.0, 0.0]],
    )
    for t in np.linspace(0.0, 40.0, 41):
        for got, want in zip(ref(t), ref.evaluate_reference(t), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-12)


def test_the_paper_3r_dynamic_regressor_kernel_is_the_reference():
    from vservo.model.dynamic_regressors import make_dynamic_regressor

    reg = make_dynamic_regressor("paper_3r", Robot.load("paper_3r"))
    rng = np.random.default_rng(9)
    for _ in range(20):
        q, v, v_r, a_r = rng.normal(0.0, 1.5, (4, 3))
        np.testing.assert_allclose(
            reg.regressor(q, v, v_r, a_r), reg.regressor_reference(q, v, v_r, a_r), rtol=1e-15
        )


@pytest.mark.parametrize(
    ("source", "regressor"), [("paper_3r", "paper_3r"), ("ur5", "base"), ("ur5", "full")]
)
def test_the_slotine_li_kernel_is_its_two_equations(source, regressor):
    from vservo.controllers import DynamicInput, SlotineLiAdaptive
    from vservo.model.dynamic_regressors import make_dynamic_regressor

    robot = Robot.load(source)
    reg = make_dynamic_regressor(regressor, robot)
    rng = np.random.default_rng(4)
    d, n = reg.n_params, robot.n
    K_D = np.diag(rng.uniform(1.0, 3.0, n))
    gamma = np.diag(rng.uniform(0.1, 1.0, d))
    ctrl = SlotineLiAdaptive(np.zeros(d), reg, K_D=K_D, gamma_d=gamma)
    ctrl.configure(ControllerContext(robot))
    for _ in range(10):
        q, v, u, u_dot = rng.normal(0.0, 1.0, (4, n))
        a_hat = rng.normal(0.0, 1.0, d)
        tau, a_dot, diag = ctrl.compute(0.0, a_hat, DynamicInput(q, v, u, u_dot))
        Y = reg.regressor(q, v, u, u_dot)
        sigma = v - u
        np.testing.assert_allclose(tau, Y @ a_hat - K_D @ sigma, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a_dot, -gamma @ (Y.T @ sigma), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(diag["sigma"], sigma)
    assert ctrl.paper3r_kernel_ == (regressor == "paper_3r")  # fused regressor + update
    # the standard parameterizations: the two polarized terms, not Y, reach the kernel
    assert (ctrl.polarized_ is not None) == (regressor in ("base", "full"))


def test_the_slotine_li_kernel_reads_one_regressor_or_two_terms_and_their_columns():
    rng = np.random.default_rng(8)
    n, D = 4, 7
    Y_g, Y_0 = rng.normal(size=(2, n, D))
    columns = np.array([0, 2, 3, 6], dtype=np.int64)
    K, sigma = np.diag(rng.uniform(1, 2, n)), rng.normal(size=n)
    for Y, Y0, cols in ((Y_g, np.zeros(0), np.zeros(0, np.int64)), (Y_g, Y_0, columns)):
        full = Y if Y0.size == 0 else (Y - Y0)[:, cols]
        d = full.shape[1]
        a_hat, gamma = rng.normal(size=d), np.diag(rng.uniform(0.1, 1, d))
        tau, a_dot = np.empty(n), np.empty(d)
        kernels.slotine_li(cols, sigma, K, gamma, tau, Y, Y0, a_hat, a_dot)
        np.testing.assert_allclose(tau, full @ a_hat - K @ sigma, rtol=1e-12)
        np.testing.assert_allclose(a_dot, -gamma @ (full.T @ sigma), rtol=1e-12)


def test_the_slotine_li_kernel_refuses_columns_outside_the_regressor():
    n, D = 3, 5
    Y = np.zeros((n, D))

    def call(columns):
        kernels.slotine_li(
            np.array(columns, dtype=np.int64),
            np.zeros(n),
            np.eye(n),
            np.eye(2),
            np.empty(n),
            Y,
            Y,
            np.zeros(2),
            np.empty(2),
        )

    call([0, 4])
    for columns in ([0, 5], [-1, 2], [0, 1, 2]):
        with pytest.raises(ValueError, match="buffer sizes"):
            call(columns)


def test_strided_and_integer_inputs_reach_the_kernels_as_float64():
    """The kernels read raw float64 buffers: a strided view or an integer array must be
    converted, never reinterpreted."""
    ctrl, robot = _controller("paper_3r", "corrected", "measured", "euclidean", (None, None))
    x, inp = _inputs(ctrl, robot, np.random.default_rng(5))
    strided = np.repeat(x, 2)[::2]  # the same numbers, not contiguous
    assert not strided.flags["C_CONTIGUOUS"]
    ints = inp._replace(q=np.array([0, -1, 2]), s_d=np.array([200, -50, 100]))
    for args in ((strided, inp), (x, ints)):
        fast, fast_dot, _ = ctrl.compute(0.5, *args)
        ref, ref_dot, _ = ctrl.compute_reference(0.5, *args)
        np.testing.assert_allclose(fast.u, ref.u, rtol=1e-9)
        np.testing.assert_allclose(fast_dot, ref_dot, rtol=1e-9, atol=1e-12)


class _ReorderedCameraOnly(CameraOnly):
    """A CameraOnly subclass may change its tensors: the kernel must read them, not J."""

    def tensors(self, q, v):
        B_perp, B_z, B_perp_dot, B_z_dot = super().tensors(q, v)
        return 0.5 * B_perp, B_z, 0.5 * B_perp_dot, B_z_dot


def test_camera_only_reaches_the_kernel_as_its_jacobians_and_a_subclass_as_its_tensors():
    ctrl, robot = _controller("ur5", "corrected", "measured", "euclidean", (None, None))
    assert ctrl.camera_only_ and ctrl.kernel_flags_ & 64
    sub = IndirectAdaptiveIBVS(
        ctrl.a_perp0_, ctrl.a_z0_, _ReorderedCameraOnly(robot), p_xyo0=[200.0, -10.0]
    )
    sub.configure(ControllerContext(robot))
    assert not sub.camera_only_ and not sub.kernel_flags_ & 64
    rng = np.random.default_rng(5)
    while True:  # a draw where neither Jacobian estimate is singular
        x, inp = _inputs(sub, robot, rng)
        try:
            ref, ref_dot, _ = sub.compute_reference(0.5, x, inp)
            ctrl.compute_reference(0.5, x, inp)
            break
        except SingularJacobianError:
            continue
    fast, fast_dot, _ = sub.compute(0.5, x, inp)
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-9)
    np.testing.assert_allclose(fast_dot, ref_dot, rtol=1e-9, atol=1e-12)
    # and the halved tensors do change the loop: the subclass was not read as plain J
    plain = IndirectAdaptiveIBVS(
        ctrl.a_perp0_, ctrl.a_z0_, CameraOnly(robot), p_xyo0=[200.0, -10.0]
    )
    plain.configure(ControllerContext(robot))
    assert not np.allclose(plain.compute(0.5, x, inp)[0].u, fast.u)


def test_the_camera_only_flag_refuses_tensors_of_another_size():
    ctrl, robot = _controller("ur5", "corrected", "measured", "euclidean", (None, None))
    x, inp = _inputs(ctrl, robot, np.random.default_rng(6))
    B_perp = ctrl.regressor_.tensors(inp.q, inp.v)[0]
    out = np.empty(2 * robot.n + 4 + x.size - 2)
    with pytest.raises(ValueError, match="buffer sizes"):
        kernels.indirect_ibvs(
            x, B_perp, np.zeros(0), B_perp, np.zeros(0), inp.p_xy, inp.a, inp.a_dot,
            inp.p_d, inp.p_d_dot, inp.p_d_ddot, inp.v, ctrl.kernel_par_, ctrl.gamma_, out,
            robot.n, 6, 3, ctrl.kernel_flags_,
        )  # fmt: skip


def test_the_camera_angle_structure_kernel_is_the_reference():
    """The paper 3R with ``structure: camera_angle``, at random states around the physical set
    (link scales at and below their bounds, depth parameters at theirs: the active set and the
    depth bound both act in some draws)."""
    robot = Robot.load("paper_3r")
    ctrl = IndirectAdaptiveIBVS(
        [-5.67, -4.35, 9.82, 7.53],
        [0.027, 0.021],
        {"type": "paper_3r"},
        p_xyo0=[200.0, -10.0],
        gamma_perp=[0.6, 0.6, 0.2, 0.2],
        gamma_z=[3e-6, 6e-6],
        bounds_perp=[2.0, 28.28],
        bounds_z=[0.03, 0.13],
        structure={"type": "camera_angle", "min_fraction": 0.9},
    )
    ctrl.configure(ControllerContext(robot))
    assert ctrl.kernel_ is not None and ctrl.kernel_flags_ & 128
    lo2, lo3 = ctrl.structure_.scale_bounds
    rng = np.random.default_rng(12)
    held = []  # per draw: did the depth bound hold a component?
    for _ in range(60):
        x, inp = _inputs(ctrl, robot, rng)
        phi = rng.uniform(-np.pi, np.pi)
        m2, m3 = (lo2, lo3) * rng.choice([0.98, 1.0, 1.5], 2)
        c, s = np.cos(phi), np.sin(phi)
        x[2:6] = np.array([c * m2, c * m3, s * m2, s * m3]) + rng.normal(0.0, 0.05, 4)
        x[6:8] = ctrl.structure_.z_bounds * rng.choice([0.99, 1.3], 2)
        try:
            ref, x_dot, diag = ctrl.compute_reference(0.5, x, inp)
        except SingularJacobianError:
            continue
        fast, fast_dot, fast_diag = ctrl.compute(0.5, x, inp)
        for got, want in ((fast.u, ref.u), (fast.u_dot, ref.u_dot), (fast_dot, x_dot)):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        assert fast_diag["camera_angle"] == pytest.approx(diag["camera_angle"], abs=1e-9)
        held.append(bool(np.any(x_dot[6:8] == 0.0)))
    assert 0 < sum(held) < len(held) and len(held) > 30


@pytest.mark.parametrize("bounds", [None, [[-300.0, 250.0], [-200.0, 220.0]]])
def test_in_view_passes_only_what_camera_visibility_accepts(bounds):
    """The per-step check's kernel: True only where Camera.visibility says visible, for a
    finite state (False may also mean "on the border": the Python check decides there)."""
    from vservo.model.camera import Camera, look_at_rotation

    rng = np.random.default_rng(11)
    position = np.array([0.3, -0.2, 1.0])
    camera = Camera(
        np.array([600.0, 580.0]),
        np.array([5.0, -3.0]),
        look_at_rotation(position, np.zeros(3)),
        position,
        image_bounds=bounds,
    )
    cam = np.array([*camera._r, *camera._c, *camera._f])
    flat = np.zeros(0) if bounds is None else np.ravel(bounds).astype(float)
    x = np.ones(5)
    verdicts = set()
    for _ in range(400):
        p = rng.normal(0.0, 0.6, 3)
        visible = camera.visibility(p) is None
        assert kernels.in_view(x, p, cam, flat) == visible
        verdicts.add(visible)
    assert verdicts == {True, False}
    p = np.zeros(3)
    assert camera.visibility(p) is None and kernels.in_view(x, p, cam, flat)
    for bad in (np.nan, np.inf):
        assert not kernels.in_view(np.array([1.0, bad]), p, cam, flat)
    with pytest.raises(ValueError, match="in_view: buffer sizes"):
        kernels.in_view(x, p, cam, np.zeros(3))


def test_all_finite_is_numpys_isfinite_on_both_buffers():
    from vservo.kernels import all_finite

    rng = np.random.default_rng(2)
    a, b = rng.normal(size=7), rng.normal(size=40)
    assert kernels.all_finite(a, b) and kernels.all_finite(np.zeros(0), b)
    for bad in (np.nan, np.inf, -np.inf):
        for which in (a, b):
            which[3] = bad
            assert not kernels.all_finite(a, b)
            assert not all_finite(a, b) and not all_finite(which)
            which[3] = 0.5
    assert all_finite(a, b) and all_finite(a[::2]) and all_finite(np.arange(4))
    with pytest.raises(TypeError, match=r"float64 array, got numpy\.ndarray of format 'i'"):
        kernels.all_finite(np.zeros(3), np.zeros(3, dtype=np.int32))


def _python(code: str, cwd: Path | None = None, **env: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter importing this process's vservo (a crash is its exit
    status, not pytest's): started in the folder that holds it (``python -c`` puts its working
    folder first on the path, so from a clone's root a plain install's tests would import the
    source tree instead); with ``cwd``, started there, its own vservo not put on the path."""
    environ = {k: v for k, v in os.environ.items() if k != "VSERVO_KERNELS"} | env
    if cwd is None:
        root = str(Path(vservo.__file__).resolve().parents[1])
        paths = [root, os.environ.get("PYTHONPATH")]
        environ["PYTHONPATH"] = os.pathsep.join(filter(None, paths))
        cwd = Path(root)
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        env=environ,
        cwd=cwd,
        check=False,
    )


def test_buffers_of_another_element_type_are_refused_not_reinterpreted():
    """int64, float32, bytes or big-endian buffers of the right byte length are refused with
    a TypeError naming the format (before: read as doubles), outputs must be writable."""
    terms, out = np.array([[0.0, 30.0, 0.6, 0.0]]), np.empty(9)
    offset = np.array([210.0, -60.0, 95.0])
    kernels.sum_of_sines(0.5, terms, offset, out)  # the valid call
    hostile = {
        "l": terms.astype(np.int64),
        "f": np.zeros(8, np.float32),
        "B": bytes(32),
        ">d": terms.astype(">f8"),
    }
    for fmt, bad in hostile.items():
        with pytest.raises(TypeError, match=rf"float64 array, got .* of format '{fmt}'"):
            kernels.sum_of_sines(0.5, bad, offset, out)
    read_only = np.empty(9)
    read_only.setflags(write=False)
    with pytest.raises((TypeError, ValueError, BufferError), match=r"read-only|writable"):
        kernels.sum_of_sines(0.5, terms, offset, read_only)
    with pytest.raises((TypeError, ValueError, BufferError), match="contiguous"):
        kernels.sum_of_sines(0.5, terms, np.zeros(6)[::2], out)
    columns = np.array([0.0, 1.0])  # Slotine-Li's columns are int64, not doubles
    with pytest.raises(TypeError, match="int64 array"):
        kernels.slotine_li(columns, np.zeros(2), np.eye(2), np.eye(2), np.empty(2),
                           np.zeros((2, 2)), np.zeros(0), np.zeros(2), np.empty(2))  # fmt: skip


@pytest.mark.parametrize(
    "case",
    [
        # SumOfSines' feature column: NaN or 1e9 segfaulted, 3 or -1 wrote past the 9 doubles
        "k.sum_of_sines(0.5, np.array([[{bad}, 30.0, 0.6, 0.0]]), np.ones(3), np.empty(9))",
        # the packed tree's joint count, cast to an integer before any check
        "t = np.zeros(4 + 18); t[0] = {bad}; k.slotine_li_tree(t, np.zeros(0, np.int64), "
        "*[np.zeros(1)] * 2, np.eye(1), np.ones(10), *[np.empty(1)] * 2, *[np.zeros(1)] * 2, "
        "np.zeros(10), np.empty(10))",
    ],
    ids=["sines_feature", "tree_joints"],
)
@pytest.mark.parametrize("bad", ["float('nan')", "1e9", "-1e9", "3", "-1", "0.5"])
def test_indices_read_from_buffers_are_checked_in_c(case: str, bad: str):
    proc = _python(f"import numpy as np; import vservo._kernels as k; {case.format(bad=bad)}")
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.strip().splitlines()[-1].startswith("ValueError: "), proc.stderr


def test_the_rk_loop_checks_its_sample_index_and_step_sizes():
    """A negative sample index read before the samples; a step or smallest step not > 0, or
    a NaN or infinite time, looped forever."""
    from vservo.simulation.integrators import EmbeddedRK

    rk = EmbeddedRK("dopri5")
    tab = rk._tab

    def call(k=0, t=0.0, t_end=0.01, h=1e-3, h_min=1e-7, f=lambda t, x: -x):
        return kernels.erk_integrate(
            f, lambda t, x: None, lambda t, x: None, np.empty,
            np.ascontiguousarray, t, np.ones(2), -np.ones(2), t_end, np.array([0.005, 0.01]),
            k, np.ascontiguousarray(tab.c), rk._a_square, np.ascontiguousarray(tab.b),
            np.ascontiguousarray(tab.e), tab.order, 1e-6, 1e-9, h, 0.01, h_min, np.zeros(3),
        )  # fmt: skip

    assert call()[0] == 0
    for bad in ({"k": -1}, {"k": 3}, {"h": 0.0}, {"h": -1.0}, {"h_min": 0.0},
                {"h_min": float("nan")}, {"t": float("nan")}, {"t_end": float("inf")}):  # fmt: skip
        with pytest.raises(ValueError, match="erk_integrate: buffer sizes, sample index"):
            call(**bad)
    # a NaN first step ends the loop: a non-finite derivative, or (f finite) an underflow
    assert call(h=float("nan"))[0] == 2
    assert call(h=float("nan"), f=lambda t, x: np.ones(2))[0] == 1  # before: endless


def test_limits_are_the_headers_and_fits_checks_them():
    assert LIMITS == {"joints": 64, "parameters": 256, "tree_joints": 64,
                      "tree_parameters": 256, "point_features": 128, "stages": 8}  # fmt: skip
    assert fits() and fits(joints=64, parameters=256) and fits(point_features=128)
    assert not fits(joints=65) and not fits(joints=3, parameters=257)
    assert not fits(point_features=144)  # a 9 x 8 checkerboard: point IBVS's reference


class Float32Paper3R(Paper3R):
    """A plugin parameterization whose tensors come back as float32."""

    def tensors(self, q, v):
        return tuple(np.asarray(b, np.float32) for b in super().tensors(q, v))


def test_a_plugin_parameterization_returning_float32_runs_compiled():
    """Its tensors reach the compiled right-hand side as float64 (before: a traceback,
    'cascade_kinematic: buffer sizes do not match')."""
    cfg = load_yaml("paper_3r.yaml")[0]
    cfg["kinematic_loop"]["params"]["parameterization"] = "test_kernels:Float32Paper3R"
    cfg["simulation"]["duration"] = 0.2
    exp = experiment_from_dict(cfg, "<float32 plugin>")
    runner = exp.runner()
    assert runner._compiled is not None  # the compiled rhs serves it
    result = exp.run()
    assert result.stop_reason is None, result.stop_reason
    assert np.all(np.isfinite(result.signals["q"]))


_BLOCK_KERNELS = """
    import importlib.abc, sys, warnings
    warnings.simplefilter("default")

    class Block(importlib.abc.MetaPathFinder):  # as if the extension were not built
        def find_spec(self, name, path, target=None):
            if name == "vservo._kernels":
                raise ImportError("not built")

    sys.meta_path.insert(0, Block())
"""


@pytest.mark.parametrize("installed", [False, True])
def test_missing_kernels_warn_once_when_they_could_be_there(tmp_path, installed):
    """A compiler on the PATH, or a compiled vservo installed elsewhere on sys.path: one
    RuntimeWarning per process (importing twice, running twice); none with VSERVO_KERNELS=0,
    none with neither."""
    import shutil

    code = _BLOCK_KERNELS
    env = {}
    # a source tree of this vservo without its kernels (setup.py beside the package), first
    # on the path: what a python started in a clone's root imports after a plain install
    src = tmp_path / "src"
    shutil.copytree(
        Path(vservo.__file__).parent, src / "vservo",
        ignore=shutil.ignore_patterns("*.so", "__pycache__"),
    )  # fmt: skip
    (src / "setup.py").write_text("")
    code += f"    sys.path.insert(0, {str(src)!r})\n"
    if installed:  # a site-packages holding a compiled vservo, no compiler
        site = tmp_path / "site" / "vservo"
        site.mkdir(parents=True)
        (site / "_kernels.cpython-311-x86_64-linux-gnu.so").write_bytes(b"")
        (site / "_kernels.abi3.so").write_bytes(b"")
        code += f"    sys.path.append({str(tmp_path / 'site')!r})\n"
        env = {"CC": "no-such-compiler-here", "PATH": "/nonexistent"}
    else:
        env = {"CC": sys.executable}  # any program on the PATH stands for the compiler
    code += """
    import vservo.kernels, importlib
    from vservo.model.reference import SumOfSines
    assert vservo.kernels.compiled is None and vservo.kernels.__file__.startswith(SRC)
    SumOfSines([0.0, 0.0, 1.0])(0.5); SumOfSines([0.0, 0.0, 1.0])(0.7)
    import vservo.kernels
    print("elsewhere:", vservo.kernels._installed_elsewhere())
    """.replace("SRC", repr(str(src)))
    # a compiled vservo on the child's path besides the fake one: the one this suite tests
    # when it runs from a plain install (its site-packages), which the warning names first
    proc = _python(code, cwd=tmp_path, **env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("RuntimeWarning") == 1, proc.stderr
    elsewhere = proc.stdout.split("elsewhere:")[1].strip() != "None"
    assert elsewhere or not installed
    why = "a compiled vservo is installed in" if elsewhere else "a C compiler"
    assert "vservo: the compiled kernels are missing from" in proc.stderr and why in proc.stderr
    assert "pip install -e ." in proc.stderr
    neither = {"CC": "no-such-compiler", "PATH": "/nonexistent"}
    for quiet in ({"VSERVO_KERNELS": "0", **env}, neither):
        if elsewhere and "VSERVO_KERNELS" not in quiet:
            continue  # a compiled copy is still there: that case warns (above)
        bare = code.replace("assert vservo.kernels.compiled is None and", "assert")
        proc = _python(bare.replace('print("elsewhere:"', '("elsewhere:"'), cwd=tmp_path, **quiet)
        assert proc.returncode == 0 and "RuntimeWarning" not in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    ("config", "limit"),
    [
        ("paper_3r_direct_mrac.yaml", "joints"),
        ("paper_3r_calibrated.yaml", "joints"),
        ("paper_3r.yaml", "joints"),
        ("paper_3r.yaml", "parameters"),
        ("ur5_eye_in_hand_point_ibvs.yaml", "point_features"),
    ],
)
def test_beyond_a_kernels_limits_the_reference_runs(monkeypatch, config, limit):
    """Decided once, when the loop configures (before: MRAC, calibrated and point IBVS
    called their kernels whatever the size, which refused them mid-run): with the limit set
    below this arm, the loop runs its reference, the same run to 1e-9."""
    import vservo.kernels

    cfg = load_yaml(config)[0]
    cfg["simulation"]["duration"] = 0.05
    fast = experiment_from_dict(cfg, config)

    def uses_kernel(kin) -> bool:  # the decision each loop takes when it configures
        return kin.kernel_ is not None if config == "paper_3r.yaml" else kin.kernel_fits_

    assert uses_kernel(fast.runner().kinematic)
    monkeypatch.setitem(vservo.kernels.LIMITS, limit, 2)
    slow = experiment_from_dict(cfg, config)
    assert not uses_kernel(slow.runner().kinematic)
    monkeypatch.undo()
    want = slow.run().signals["q"]  # the runner's loops were configured under the limit
    got = fast.run().signals["q"]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_slotine_li_beyond_the_kernels_parameters_runs_its_two_equations(monkeypatch):
    """More base parameters than the kernels take (a 38-joint chain from ``vservo init`` has
    260): Slotine-Li runs (21)-(22) in numpy, decided when it configures (before: the tree
    kernel refused them, 'slotine_li_tree: buffer sizes or tree do not match')."""
    import vservo.kernels
    from vservo.controllers import DynamicInput, SlotineLiAdaptive
    from vservo.model.dynamic_regressors import make_dynamic_regressor

    robot = Robot.load("ur5")
    reg = make_dynamic_regressor("base", robot)
    d, n = reg.n_params, robot.n
    monkeypatch.setitem(vservo.kernels.LIMITS, "parameters", d - 1)
    ctrl = SlotineLiAdaptive(np.zeros(d), reg, K_D=2.0, gamma_d=0.5)
    ctrl.configure(ControllerContext(robot))
    assert not ctrl.kernel_ready_ and not ctrl.kernel_fits_ and ctrl.tree_ is None
    monkeypatch.undo()  # a kernel call now would be refused: none is made
    monkeypatch.setattr(kernels, "slotine_li", None)
    rng = np.random.default_rng(6)
    q, v, u, u_dot = rng.normal(0.0, 1.0, (4, n))
    a_hat = rng.normal(0.0, 1.0, d)
    tau, a_dot, _ = ctrl.compute(0.0, a_hat, DynamicInput(q, v, u, u_dot))
    Y = reg.regressor(q, v, u, u_dot)
    np.testing.assert_allclose(tau, Y @ a_hat - 2.0 * (v - u), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a_dot, -0.5 * (Y.T @ (v - u)), rtol=1e-12, atol=1e-12)


def test_an_installed_copy_without_kernels_does_not_warn(tmp_path):
    """Not a source tree (no setup.py beside it: an install whose build failed), a compiler
    on the PATH: no warning, rebuilding would fail again."""
    import shutil

    site = tmp_path / "site"
    shutil.copytree(
        Path(vservo.__file__).parent, site / "vservo",
        ignore=shutil.ignore_patterns("*.so", "*.c", "*.h", "__pycache__"),
    )  # fmt: skip
    code = (
        _BLOCK_KERNELS
        + f"""
    sys.path.insert(0, {str(site)!r})
    import vservo.kernels
    assert vservo.kernels.compiled is None and vservo.kernels.__file__.startswith({str(site)!r})
    print("elsewhere:", vservo.kernels._installed_elsewhere())
    """
    )
    proc = _python(code, cwd=tmp_path, CC=sys.executable)
    assert proc.returncode == 0, proc.stderr
    if proc.stdout.split("elsewhere:")[1].strip() == "None":
        assert "RuntimeWarning" not in proc.stderr, proc.stderr
    else:  # this suite run from a plain install: its compiled copy is there, and named
        assert proc.stderr.count("a compiled vservo is installed in") == 1, proc.stderr
