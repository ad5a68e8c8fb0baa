"""A fuzz of the compiled kernels' Python entry points (``vservo._kernels``), in a subprocess so
that a crash (a segfault is exit -11) fails the test instead of killing pytest.

Each entry point has a template of valid arguments (the sizes its C comment documents); a
case mutates one to three of them: a buffer's size (one short, one long, empty, large), its
element type at the same byte length (int64, float32, bytes), its strides, a read-only
output, non-finite or huge values, a non-buffer; an int argument out of range; a float one
NaN or infinite; and the indices some buffers hold (SumOfSines' feature column, the packed
tree's joint count, parents, kinds and velocity indices, Slotine-Li's columns, the RK loop's
sample index). Every case must return or raise a Python exception. (The RK loop's times and
tolerances are fuzzed with values that cannot make its span legitimately endless.) The CI
run is bounded (a few seconds); a larger campaign by hand::

    python tests/test_kernel_fuzz.py 200000 [seed]

prints ``cases=… raised=… returned=…`` and exits 0 unless the interpreter dies.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import vservo
from vservo.kernels import compiled

Template = tuple[Callable, list, set[int]]  # kernel, its arguments, the indices it writes


def _tree(n: int) -> np.ndarray:
    """A packed chain of n revolute joints (the layout of kinematic_tree)."""
    rec = []
    for i in range(1, n + 1):
        axis = np.eye(3)[i % 3]
        rec += [i - 1, 0, i - 1, *axis, *np.eye(3).ravel(), 0.1, 0.0, 0.0]
    return np.array([n, 0.0, 0.0, -9.81, *rec])


def templates() -> dict[str, Template]:
    """Valid arguments for every entry point (small sizes: n = 3 or 6 joints, 4 points)."""
    k = compiled
    z = np.zeros
    rng = np.random.default_rng(0)
    r = rng.normal
    n, p, q = 3, 4, 2
    m = p + q
    cam = np.array([*np.eye(3).ravel(), 0.0, 0.0, -1.0, 600.0, 600.0, 320.0, 240.0])
    par = np.zeros(43)
    par[15] = 1e-9
    terms = np.array([[0, 30.0, 0.6, 0.0], [1, 30.0, 0.6, 1.6], [2, 3.0, 0.1, 0.0]])
    off = np.array([210.0, -60.0, 95.0])
    from vservo.simulation.integrators import EmbeddedRK

    rk = EmbeddedRK("dopri5")
    tab = rk._tab
    N, nv = 4, 6
    tpl: dict[str, Template] = {
        "indirect_ibvs": (k.indirect_ibvs, [
            r(size=2 + m), r(size=2 * p * n), r(size=q * n), r(size=2 * p * n), r(size=q * n),
            r(size=2), 1e-3, 0.0, r(size=3), r(size=3), r(size=3), r(size=n), par,
            np.eye(m).ravel(), z(2 * n + 4 + m), n, p, q, 0], {14}),
        "paper3r_tensors": (k.paper3r_tensors, [r(size=3), r(size=3), 1.0, z(60)], {3}),
        "sum_of_sines": (k.sum_of_sines, [0.5, terms, off, z(9)], {3}),
        "paper3r_dynamic": (k.paper3r_dynamic, [r(size=3) for _ in range(4)] + [z(18)], {4}),
        "cascade_kinematic": (k.cascade_kinematic, [
            cam, 1.0, terms, off, par, np.eye(m).ravel(), z(5 * n + 17 + m), n, p, q, 0, 1.0,
            r(size=9), r(size=6), r(size=3), z(3), 0.5, r(size=2 + m), r(size=n), r(size=n),
            np.array([0.0, 0.0, 0.5]), z(2 * n + 2 + m)], {6, 15, 21}),
        "mrac_ibvs": (k.mrac_ibvs, [
            r(size=12), r(size=3 * n), r(size=3 * n), r(size=2), 1e-3, 0.0, r(size=3),
            r(size=3), r(size=3), r(size=12), np.eye(5).ravel(), np.eye(4).ravel(),
            z(2 * n + 14), n], {12}),
        "calibrated_ibvs": (k.calibrated_ibvs, [
            r(size=3 * n), r(size=3 * n), r(size=n), r(size=2), 1e-3, 0.0, r(size=3),
            r(size=3), r(size=3), r(size=9), np.eye(3).ravel(), np.array([320.0, 240.0, 1e-9]),
            0, z(2 * n), n], {13}),
        "all_finite": (k.all_finite, [r(size=7), r(size=4)], set()),
        "in_view": (k.in_view, [r(size=5), np.array([0.0, 0.0, 0.5]), cam,
                                np.array([0.0, 640.0, 0.0, 480.0])], set()),
        "slotine_li": (k.slotine_li, [
            np.array([0, 2, 5], np.int64), r(size=n), np.eye(n).ravel(), np.eye(3).ravel(),
            z(n), r(size=n * 8), r(size=n * 8), r(size=3), z(3)], {4, 8}),
        "slotine_li_paper3r": (k.slotine_li_paper3r, [
            r(size=3), r(size=3), np.eye(3).ravel(), np.eye(6).ravel(), z(3), z(3), r(size=3),
            r(size=3), r(size=6), z(6)], {4, 5, 9}),
        "erk_integrate": (k.erk_integrate, [
            lambda t, x: -x, lambda t, x: None, lambda t, x: None, np.empty,
            lambda a: np.ascontiguousarray(a, dtype=float), 0.0, np.ones(2), -np.ones(2),
            0.01, np.array([0.005, 0.01]), 0, np.ascontiguousarray(tab.c), rk._a_square,
            np.ascontiguousarray(tab.b), np.ascontiguousarray(tab.e), tab.order, 1e-6, 1e-9,
            1e-3, 0.01, 1e-7, z(3)], {21}),
        "view_kinematics": (k.view_kinematics, [
            np.eye(3).ravel(), r(size=3), r(size=3 * N), r(size=3), r(size=3),
            np.eye(3).ravel(), r(size=3), np.eye(3).ravel(), r(size=6), np.eye(3).ravel(),
            r(size=3), np.eye(3).ravel(), r(size=6), z(3 * N), z(3 * N), r(size=6 * nv),
            r(size=6 * nv), z(6 * nv), z(3 * N * nv)], {13, 14, 17, 18}),
        "relative_kinematics": (k.relative_kinematics, [
            np.eye(3).ravel(), r(size=3), np.eye(3).ravel(), r(size=6), r(size=3), r(size=3),
            np.eye(3).ravel(), r(size=6), r(size=3), z(3), z(3), r(size=6 * nv),
            r(size=6 * nv), z(3 * nv), r(size=6 * nv), r(size=6 * nv), z(3 * nv)],
            {9, 10, 13, 16}),
        "point_rates": (k.point_rates, [
            np.eye(nv).ravel(), np.eye(11).ravel(), 1.0, r(size=12), r(size=3 * N),
            r(size=3 * N * nv), r(size=2 * N), r(size=2 * N), r(size=nv), z(nv), z(11),
            z(2 * N), z(nv)], {9, 10, 11, 12}),
        "point_ibvs_law": (k.point_ibvs_law, [
            np.array([600.0, 600.0, 320.0, 240.0]), np.eye(2 * N).ravel(), 0,
            r(size=2 * N) * 50 + 300, r(size=2 * N) * 50 + 300, r(size=2 * N), np.full(N, 0.5),
            r(size=6 * nv), z(nv), z(2 * N * nv)], {8, 9}),
        "slotine_li_tree": (k.slotine_li_tree, [
            _tree(n), np.zeros(0, np.int64), r(size=n), r(size=n), np.eye(n).ravel(),
            np.ones(10 * n), z(n), z(n), r(size=n), r(size=n), r(size=10 * n), z(10 * n)],
            {6, 7, 11}),
    }  # fmt: skip
    return tpl


def _array_mutations(a: np.ndarray, writes: bool) -> list:
    """Hostile stand-ins for one float64 array argument."""
    size = a.size
    out = [
        np.zeros(size + 1), np.zeros(max(size - 1, 0)), np.zeros(0), np.zeros(size + 4096),
        np.zeros(size, np.int64), np.zeros(2 * size, np.float32), bytes(8 * size),
        bytearray(8 * size), np.zeros(2 * size)[::2], np.zeros((size, 2))[:, 0],
        np.full(size, np.nan), np.full(size, np.inf), np.full(size, -np.inf),
        np.full(size, 1e308), np.full(size, -1e308), np.full(size, 1e9), np.zeros(size),
        np.zeros(size).astype(">f8"), None, 3.0, [0.0] * size, "x" * 8 * size,
    ]  # fmt: skip
    if writes:
        ro = np.zeros(size)
        ro.setflags(write=False)
        out.append(ro)
    return out


_INTS = [-(2**31), -1, 0, 1, 2, 3, 4, 6, 63, 64, 65, 255, 256, 257, 2**31 - 1, 2**62, 10**20]
_FLOATS = [np.nan, np.inf, -np.inf, 0.0, -1.0, 1e-300, 1e308, -1e308]
# the RK loop's times, steps and tolerances: hostile but not a legitimately endless span
_RK_FLOATS = [np.nan, np.inf, -np.inf, 0.0, -1.0, 0.02]


def _index_mutations(name: str, args: list, rng: np.random.Generator) -> list:
    """The indices some buffers hold, out of range (the cases a size check cannot see)."""
    bad = [np.nan, np.inf, -np.inf, -1.0, 0.5, 3.0, 1e9, -1e9, 2.0**63, 1e308]
    a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
    if name in ("sum_of_sines", "cascade_kinematic"):
        i = 1 if name == "sum_of_sines" else 2
        a[i][rng.integers(len(a[i])), 0] = rng.choice(bad)
    elif name == "slotine_li_tree":
        tree = a[0]
        where = rng.choice([0, 4 + 18 * rng.integers(3) + rng.choice([0, 1, 2])])
        tree[where] = rng.choice([*bad, 3.0, 2.0, 64.0, 65.0])
        if rng.random() < 0.5:
            cols = [[-1], [30], [2**62], [5, 5], [7, 3], [0, 1, 2]]
            a[1] = np.array(cols[rng.integers(len(cols))], np.int64)
            a[5], a[10], a[11] = np.ones(len(a[1])), np.zeros(len(a[1])), np.zeros(len(a[1]))
    elif name == "slotine_li":
        cols = [[-1, 0, 1], [0, 8, 1], [2**62, 0, 1], [0, 1, -(2**62)]]
        a[0] = np.array(cols[rng.integers(len(cols))], np.int64)
    elif name == "erk_integrate":
        a[10] = int(rng.choice([-1, -(2**62), 3, 2**62]))
    return a


def _case(tpl: dict[str, Template], rng: np.random.Generator) -> tuple[Callable, list]:
    """One mutated call: 1 to 3 arguments of one entry point replaced (or its indices)."""
    name = list(tpl)[rng.integers(len(tpl))]
    fn, args, writes = tpl[name]
    if rng.random() < 0.15:
        return fn, _index_mutations(name, args, rng)
    a = list(args)
    for _ in range(rng.integers(1, 4)):
        i = int(rng.integers(len(a)))
        x = args[i]
        if isinstance(x, np.ndarray):
            choices = _array_mutations(x, i in writes)
            a[i] = choices[rng.integers(len(choices))]
        elif isinstance(x, bool | int):
            a[i] = int(rng.choice(_INTS))
        elif isinstance(x, float):
            a[i] = float(rng.choice(_RK_FLOATS if name == "erk_integrate" else _FLOATS))
        else:  # a callable of the RK loop
            hostile = [None, 1.0, lambda t, x: np.zeros(1), lambda t, x: "x",
                       lambda t, x: np.full(x.size, np.nan), lambda *a: 1 / 0]  # fmt: skip
            a[i] = hostile[rng.integers(len(hostile))]
    if rng.random() < 0.05:  # a missing or an extra argument
        a = a[:-1] if rng.random() < 0.5 else [*a, np.zeros(3)]
    return fn, a


def campaign(cases: int, seed: int) -> tuple[int, int]:
    """``(raised, returned)`` over ``cases`` mutated calls, plus every template call once."""
    tpl = templates()
    raised = returned = 0
    for fn, args, _ in tpl.values():  # the templates themselves are valid
        fn(*args)
    rng = np.random.default_rng(seed)
    for _ in range(cases):
        fn, args = _case(tpl, rng)
        try:
            fn(*args)
        except Exception:  # any Python exception is a clean refusal
            raised += 1
        else:
            returned += 1
    return raised, returned


def _run(cases: int, seed: int) -> subprocess.CompletedProcess:
    """The campaign in a fresh interpreter importing the vservo this process imports."""
    root = str(Path(vservo.__file__).resolve().parents[1])
    path = os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))
    return subprocess.run(
        [sys.executable, str(Path(__file__)), str(cases), str(seed)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": path},
        check=False,
    )


@pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")
@pytest.mark.parametrize("seed", [1, 2])
def test_the_fuzzed_kernels_never_crash(seed: int) -> None:
    proc = _run(3000, seed)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])
    counts = dict(item.split("=") for item in proc.stdout.split())
    assert int(counts["cases"]) == 3000
    assert int(counts["raised"]) > 1000 and int(counts["returned"]) > 100  # both kinds hit


@pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")
def test_the_fuzz_detects_a_crash() -> None:
    """The harness itself: a process that segfaults is reported as a failure (exit -11)."""
    crash = "import ctypes; ctypes.string_at(0)"
    proc = subprocess.run([sys.executable, "-c", crash], capture_output=True, timeout=60)
    assert proc.returncode != 0


if __name__ == "__main__":
    n_cases = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    n_seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    n_raised, n_returned = campaign(n_cases, n_seed)
    print(f"cases={n_cases} raised={n_raised} returned={n_returned}")
