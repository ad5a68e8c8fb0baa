"""Tests of vservo.model.reference.SumOfSines: derivatives, the paper's values, validation."""

from __future__ import annotations

import copy
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vservo
from vservo.kernels import compiled
from vservo.model.reference import ReferenceError, SumOfSines

# The paper's Section 4 reference (configs/paper_3r.yaml).
PAPER = SumOfSines(
    offset=[210.0, -60.0, 95.0],
    amplitude=[[30.0, 30.0, 3.0], [30.0, 30.0, 0.0]],
    omega=[[math.pi / 5, math.pi / 5, 0.1], [1.5 * math.pi / 5, 1.5 * math.pi / 5, 0.0]],
    phase=[[0.0, 1.6, 0.0], [0.0, 1.6, 0.0]],
)


def random_reference(seed: int) -> SumOfSines:
    rng = np.random.default_rng(seed)
    m = 3
    amp = rng.uniform(-20.0, 20.0, (m, 3))
    amp[:, 2] = rng.uniform(-2.0, 2.0, m)
    return SumOfSines(
        offset=[rng.uniform(-100, 100), rng.uniform(-100, 100), 50.0],
        amplitude=amp,
        omega=rng.uniform(0.1, 3.0, (m, 3)),
        phase=rng.uniform(-np.pi, np.pi, (m, 3)),
    )


REFERENCES = {"paper": PAPER, "random0": random_reference(0), "random1": random_reference(1)}


@pytest.mark.parametrize("name", list(REFERENCES))
@pytest.mark.parametrize("t", [0.0, 0.37, 4.2, 17.9])
def test_derivatives_match_central_differences(name: str, t: float) -> None:
    ref = REFERENCES[name]
    h = 1e-5
    p_m, v_m, _ = ref(t - h)
    p_p, v_p, _ = ref(t + h)
    _, v, acc = ref(t)
    fd_v = (p_p - p_m) / (2 * h)
    fd_a = (v_p - v_m) / (2 * h)
    np.testing.assert_allclose(v, fd_v, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(acc, fd_a, rtol=1e-6, atol=1e-6)
    # Non-trivial derivatives (so the comparison means something).
    assert np.linalg.norm(v[:2]) > 1.0
    assert np.linalg.norm(acc[:2]) > 0.1


def test_paper_reference_at_zero() -> None:
    p, v, acc = PAPER(0.0)
    expected = [210.0, -60.0 + 30.0 * math.sin(1.6) + 30.0 * math.sin(1.6), 95.0]
    np.testing.assert_allclose(p, expected, rtol=0, atol=1e-12)
    # ṗ_d(0) = Σ A ω cos(φ); p̈_d(0) = −Σ A ω² sin(φ).
    w1, w2 = math.pi / 5, 1.5 * math.pi / 5
    np.testing.assert_allclose(
        v,
        [30 * w1 + 30 * w2, 30 * w1 * math.cos(1.6) + 30 * w2 * math.cos(1.6), 3.0 * 0.1],
        atol=1e-12,
    )
    np.testing.assert_allclose(acc, [0.0, -30 * math.sin(1.6) * (w1**2 + w2**2), 0.0], atol=1e-12)


def test_paper_reference_values_elsewhere() -> None:
    t = 2.5
    w1, w2 = math.pi / 5, 1.5 * math.pi / 5
    p, _, _ = PAPER(t)
    expected = [
        210 + 30 * math.sin(w1 * t) + 30 * math.sin(w2 * t),
        -60 + 30 * math.sin(w1 * t + 1.6) + 30 * math.sin(w2 * t + 1.6),
        95 + 3 * math.sin(0.1 * t),
    ]
    np.testing.assert_allclose(p, expected, atol=1e-12)


def test_paper_reference_area_stays_positive() -> None:
    ts = np.linspace(0.0, 200.0, 4001)
    areas = np.array([PAPER(t)[0][2] for t in ts])
    assert areas.min() >= 92.0 - 1e-12
    assert areas.max() <= 98.0 + 1e-12


def test_no_terms_is_a_constant_set_point() -> None:
    ref = SumOfSines(offset=[1.0, -2.0, 30.0])
    assert ref.amplitude.shape == (0, 3)
    for t in (0.0, 3.3):
        p, v, acc = ref(t)
        np.testing.assert_array_equal(p, [1.0, -2.0, 30.0])
        np.testing.assert_array_equal(v, np.zeros(3))
        np.testing.assert_array_equal(acc, np.zeros(3))


def test_single_term_given_as_flat_rows() -> None:
    ref = SumOfSines([0.0, 0.0, 10.0], [1.0, 2.0, 3.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0])
    assert ref.amplitude.shape == (1, 3)
    np.testing.assert_allclose(ref(math.pi / 2)[0], [1.0, 2.0, 13.0])


def test_arrays_are_stored_as_float() -> None:
    ref = SumOfSines([1, 2, 3], [[0, 0, 1]], [[1, 1, 1]], [[0, 0, 0]])
    assert ref.offset.dtype == float
    assert ref.amplitude.dtype == float


# -------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "offset",
    [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [[1.0, 2.0, 3.0]], [np.nan, 0.0, 3.0], [0.0, np.inf, 3.0]],
    ids=["2", "4", "1x3", "nan", "inf"],
)
def test_bad_offset(offset) -> None:
    with pytest.raises(ReferenceError, match="offset must be 3 finite numbers"):
        SumOfSines(offset=offset)


@pytest.mark.parametrize("area", [0.0, -5.0])
def test_area_offset_must_be_positive(area: float) -> None:
    with pytest.raises(ReferenceError, match="area offset must be > 0"):
        SumOfSines(offset=[0.0, 0.0, area])


@pytest.mark.parametrize(
    ("area", "amps"),
    [(10.0, [10.0]), (10.0, [6.0, 4.0]), (10.0, [-6.0, 5.0]), (10.0, [12.0])],
    ids=["equal", "sum-equal", "abs-sum-above", "above"],
)
def test_area_offset_must_exceed_sum_of_area_amplitudes(area: float, amps) -> None:
    m = len(amps)
    amplitude = np.zeros((m, 3))
    amplitude[:, 2] = amps
    with pytest.raises(ReferenceError, match="reference area must stay positive"):
        SumOfSines([0.0, 0.0, area], amplitude, np.ones((m, 3)), np.zeros((m, 3)))


def test_area_offset_just_above_sum_is_accepted() -> None:
    amplitude = np.array([[50.0, 50.0, 6.0], [50.0, 50.0, -3.9]])
    ref = SumOfSines([0.0, 0.0, 10.0], amplitude, np.ones((2, 3)), np.zeros((2, 3)))
    assert ref(0.0)[0][2] == 10.0


@pytest.mark.parametrize("name", ["amplitude", "omega", "phase"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_terms(name: str, bad: float) -> None:
    arrays = {"amplitude": np.ones((1, 3)), "omega": np.ones((1, 3)), "phase": np.zeros((1, 3))}
    arrays[name][0, 1] = bad
    with pytest.raises(ReferenceError, match=f"{name} must be finite"):
        SumOfSines([0.0, 0.0, 10.0], **arrays)


def test_mismatched_number_of_terms() -> None:
    with pytest.raises(ReferenceError, match="one row of 3 per term"):
        SumOfSines([0.0, 0.0, 10.0], np.ones((2, 3)), np.ones((1, 3)), np.zeros((2, 3)))


@pytest.mark.parametrize("shape", [(4,), (2, 4), (1, 6)], ids=["4", "2x4", "1x6"])
def test_terms_need_three_columns(shape) -> None:
    # An (m, 3) array per term set is documented; other shapes must be rejected with a
    # ReferenceError, not a numpy reshape error nor silently regrouped into rows of 3.
    arr = np.ones(shape)
    with pytest.raises(ReferenceError):
        SumOfSines([0.0, 0.0, 100.0], arr, arr, np.zeros(shape))


def test_reference_error_is_a_value_error() -> None:
    assert issubclass(ReferenceError, ValueError)


def test_reference_is_immutable() -> None:
    with pytest.raises(AttributeError):
        PAPER.offset = np.zeros(3)  # type: ignore[misc]


ISSUE_28 = (
    "from vservo.model.reference import SumOfSines; "
    "r = SumOfSines([210.,-60.,95.], [[30.,30.,3.]], [[0.6,0.6,0.1]], [[0.,1.6,0.]]); "
    "{write}; r(0.5)"
)


def _python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter importing this process's vservo (a segfault is its
    exit status -11, not pytest's)."""
    root = str(Path(vservo.__file__).resolve().parents[1])
    path = os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))
    return subprocess.run(  # started where this vservo lives: `-c` puts its cwd first
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": path},
        cwd=root,
        check=False,
    )


def test_the_terms_array_the_kernel_binds_is_read_only() -> None:
    """The reproduction of issue 28 (a feature index of 1e9 written into the terms array the
    compiled kernel binds: a segfault) now stops at the write, with a Python exception."""
    proc = _python(ISSUE_28.format(write="r._terms_array[0, 0] = 1e9"))
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.splitlines()[-1] == "ValueError: assignment destination is read-only"


@pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")
@pytest.mark.parametrize("bad", ["1e9", "float('nan')", "3.0", "-1.0", "0.5"])
def test_a_forced_bad_feature_index_is_refused_by_the_kernel(bad: str) -> None:
    """Made writable on purpose, the array still cannot drive the kernel out of its output:
    the kernel checks each feature index (was: a segfault, or writes past the 9 doubles)."""
    write = f"r._terms_array.setflags(write=True); r._terms_array[0, 0] = {bad}"
    proc = _python(ISSUE_28.format(write=write))
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert "ValueError: sum_of_sines: terms (k, 4) with features 0, 1, 2" in proc.stderr


def test_arrays_are_read_only_contiguous_copies_even_after_a_pickle() -> None:
    """What the kernels bind by reference cannot be changed under them: the arrays are
    copies (a strided offset works: it was 'ndarray is not C-contiguous' in the kernel) and
    stay read-only through a pickle or a deep copy (numpy restores arrays writable)."""
    offset = np.array([210.0, 0.0, -60.0, 0.0, 95.0])[::2]
    ref = SumOfSines(offset, PAPER.amplitude, PAPER.omega, PAPER.phase)
    for got, want in zip(ref(3.3), PAPER(3.3), strict=True):
        np.testing.assert_array_equal(got, want)
    offset[0] = 0.0  # the caller's array is not the reference's
    assert ref.offset[0] == 210.0
    for r in (ref, pickle.loads(pickle.dumps(ref)), copy.deepcopy(ref)):
        for name in ("offset", "amplitude", "omega", "phase", "_terms_array"):
            arr = getattr(r, name)
            assert not arr.flags.writeable and arr.flags.c_contiguous and arr.dtype == float
        np.testing.assert_array_equal(r(1.0)[0], PAPER(1.0)[0])
