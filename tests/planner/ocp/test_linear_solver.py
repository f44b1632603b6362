import ctypes
import os

import casadi as ca
import numpy as np
import pytest

from planner import LapPlanner, PlannerSettings, Track
from planner.ocp import compiling as compiling_module
from planner.ocp.compiling import CompileError, cxx_compiler
from planner.ocp.linear_solver import ldl_library, ldl_options
from planner.ocp.solver import IPOPT_OPTIONS, NLPSolver

STEP = 20.0
#: CI installs g++ and sets PKPBO_REQUIRE_COMPILER, so these never skip there.
needs_cxx = pytest.mark.skipif(
    cxx_compiler() is None and not os.environ.get("PKPBO_REQUIRE_COMPILER"), reason="no C++ compiler on this machine"
)
INT, DOUBLE = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)


class MA27Calls:
    r"""The library called as Ipopt calls MA27: analysis, factorization, solves."""

    def __init__(self, matrix: np.ndarray, la: int | None = None) -> None:
        self.lib = ctypes.CDLL(str(ldl_library()))
        n = matrix.shape[0]
        rows, cols = np.nonzero(np.triu(matrix))
        # Ipopt passes every diagonal entry, zero or not, and may split an entry in two.
        diagonal = np.setdiff1d(np.arange(n), rows[rows == cols])
        rows, cols = np.concatenate([rows, diagonal]), np.concatenate([cols, diagonal])
        values = matrix[rows, cols].copy()
        split = 0
        rows, cols = np.append(rows, rows[split]), np.append(cols, cols[split])
        values = np.append(values, 0.25 * values[split])
        values[split] *= 0.75
        self.n, self.nz = ctypes.c_int(n), ctypes.c_int(rows.size)
        self.irn = np.ascontiguousarray(rows + 1, dtype=np.int32)
        self.icn = np.ascontiguousarray(cols + 1, dtype=np.int32)
        self.icntl, self.cntl = np.zeros(30, np.int32), np.zeros(5)
        self.info = np.zeros(20, np.int32)
        self.lib.ma27id(self._i(self.icntl), self._d(self.cntl))
        liw = ctypes.c_int(2 * (2 * rows.size + 3 * n + 1))
        iw, self.ikeep, iw1 = np.zeros(liw.value, np.int32), np.zeros(3 * n, np.int32), np.zeros(2 * n, np.int32)
        self.nsteps, iflag, ops = ctypes.c_int(0), ctypes.c_int(0), ctypes.c_double(0)
        self.lib.ma27ad(
            ctypes.byref(self.n),
            ctypes.byref(self.nz),
            self._i(self.irn),
            self._i(self.icn),
            self._i(iw),
            ctypes.byref(liw),
            self._i(self.ikeep),
            self._i(iw1),
            ctypes.byref(self.nsteps),
            ctypes.byref(iflag),
            self._i(self.icntl),
            self._d(self.cntl),
            self._i(self.info),
            ctypes.byref(ops),
        )
        self.values = values
        self.la = ctypes.c_int(la if la is not None else 5 * int(self.info[4]))
        self.liw = ctypes.c_int(5 * int(self.info[5]))

    @staticmethod
    def _i(array):
        return array.ctypes.data_as(INT)

    @staticmethod
    def _d(array):
        return array.ctypes.data_as(DOUBLE)

    def factorize(self) -> np.ndarray:
        self.a = np.zeros(max(self.la.value, self.nz.value))
        self.a[: self.nz.value] = self.values
        self.iw = np.zeros(self.liw.value, np.int32)
        self.maxfrt = ctypes.c_int(0)
        iw1 = np.zeros(2 * self.n.value, np.int32)
        self.lib.ma27bd(
            ctypes.byref(self.n),
            ctypes.byref(self.nz),
            self._i(self.irn),
            self._i(self.icn),
            self._d(self.a),
            ctypes.byref(self.la),
            self._i(self.iw),
            ctypes.byref(self.liw),
            self._i(self.ikeep),
            ctypes.byref(self.nsteps),
            ctypes.byref(self.maxfrt),
            self._i(iw1),
            self._i(self.icntl),
            self._d(self.cntl),
            self._i(self.info),
        )
        return self.info.copy()

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(rhs, dtype=np.float64).copy()
        w, iw1 = np.zeros(self.maxfrt.value), np.zeros(max(self.nsteps.value, 1), np.int32)
        self.lib.ma27cd(
            ctypes.byref(self.n),
            self._d(self.a),
            ctypes.byref(self.la),
            self._i(self.iw),
            ctypes.byref(self.liw),
            self._d(w),
            ctypes.byref(self.maxfrt),
            self._d(x),
            self._i(iw1),
            ctypes.byref(self.nsteps),
            self._i(self.icntl),
            self._i(self.info),
        )
        return x


def kkt_matrix(n_x: int, n_c: int, seed: int, convex: bool = False) -> np.ndarray:
    r"""``[H A^T; A 0]`` with a banded ``H`` and ``A``, rows and columns shuffled."""
    rng = np.random.default_rng(seed)
    H = np.diag(rng.uniform(0.5, 2.0, n_x) if convex else rng.uniform(-1.0, 2.0, n_x))
    for k in range(n_x - 1):
        H[k, k + 1] = H[k + 1, k] = 0.3 * rng.standard_normal()
    A = np.zeros((n_c, n_x))
    for i in range(n_c):
        columns = (2 * i + np.arange(3)) % n_x
        A[i, columns] = rng.standard_normal(3)
    K = np.block([[H, A.T], [A, np.zeros((n_c, n_c))]])
    shuffle = rng.permutation(n_x + n_c)
    return K[np.ix_(shuffle, shuffle)]


@needs_cxx
@pytest.mark.parametrize("seed", range(5))
def test_solves_and_inertia_match_dense_linear_algebra(seed):
    K = kkt_matrix(30, 12, seed)
    calls = MA27Calls(K)
    info = calls.factorize()
    assert info[0] == 0
    assert info[14] == np.sum(np.linalg.eigvalsh(K) < 0)
    rhs = np.random.default_rng(seed).standard_normal(K.shape[0])
    np.testing.assert_allclose(calls.solve(rhs), np.linalg.solve(K, rhs), rtol=1e-8, atol=1e-10)


@needs_cxx
def test_two_constraints_on_one_variable_are_not_a_singular_leading_block():
    # Plain minimum degree eliminated x1, c1 and then c2 (zero Schur complement); the
    # order must give c2 its own partner first.
    K = np.array([[2.0, 0.0, 1.0, 1.0], [0.0, 3.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]])
    calls = MA27Calls(K)
    assert calls.factorize()[0] == 0
    rhs = np.array([1.0, -2.0, 0.5, 3.0])
    np.testing.assert_allclose(calls.solve(rhs), np.linalg.solve(K, rhs), rtol=1e-12)
    assert calls.info[14] == np.sum(np.linalg.eigvalsh(K) < 0)


@needs_cxx
def test_a_singular_matrix_is_reported_singular_as_ma27_does():
    K = kkt_matrix(10, 4, 0, convex=True)
    K[:, 0] = K[0, :] = 0.0  # a variable in nothing
    assert MA27Calls(K).factorize()[0] == 3


@needs_cxx
def test_too_little_workspace_asks_for_more():
    K = kkt_matrix(30, 12, 1)
    calls = MA27Calls(K, la=10)
    info = calls.factorize()
    assert info[0] == -4 and info[1] > 10
    calls.la = ctypes.c_int(int(info[1]))
    assert calls.factorize()[0] == 0


@needs_cxx
def test_an_index_out_of_range_is_refused_by_the_analysis():
    K = kkt_matrix(6, 2, 0)
    calls = MA27Calls(K)
    calls.irn[0] = 99
    calls.lib.ma27ad(
        ctypes.byref(calls.n),
        ctypes.byref(calls.nz),
        calls._i(calls.irn),
        calls._i(calls.icn),
        calls._i(np.zeros(1000, np.int32)),
        ctypes.byref(ctypes.c_int(1000)),
        calls._i(calls.ikeep),
        calls._i(np.zeros(12, np.int32)),
        ctypes.byref(calls.nsteps),
        ctypes.byref(ctypes.c_int(0)),
        calls._i(calls.icntl),
        calls._d(calls.cntl),
        calls._i(calls.info),
        ctypes.byref(ctypes.c_double()),
    )
    assert calls.info[0] == 1


@pytest.fixture(scope="module")
def planners():
    track = Track.handling_course()
    return LapPlanner(track, PlannerSettings(step_m=STEP, linear_solver="ldl")), LapPlanner(
        track, PlannerSettings(step_m=STEP, linear_solver="mumps")
    )


@needs_cxx
@pytest.mark.parametrize(
    "theta", [[-1.0, -1.0, -1.0, -2.0, -2.0], [-3.0, -3.0, -2.0, -3.0, -3.0], [1.0, 1.0, 0.5, 1.0, 1.0]]
)
def test_ldl_and_mumps_plan_the_same_lap(planners, theta):
    ldl, mumps = planners
    assert (ldl.linear_solver, mumps.linear_solver) == ("ldl", "mumps")
    a, b = ldl.solve(theta), mumps.solve(theta)
    assert a.success and b.success
    assert a.iterations == b.iterations
    assert a.lap_time_s == pytest.approx(b.lap_time_s, rel=1e-12)
    np.testing.assert_allclose(a.solution.x, b.solution.x, rtol=1e-7, atol=1e-9)


@needs_cxx
def test_a_lap_that_fails_with_ldl_is_solved_again_with_mumps(planners):
    ldl, mumps = planners
    theta = [-1.0, -1.0, -1.0, -2.0, -2.0]
    failing = ca.nlpsol(
        "lap",
        "ipopt",
        ldl.lap_ocp.nlp,
        {**IPOPT_OPTIONS, **ldl._derivative_options, **ldl_options(), "ipopt.max_iter": 2},
    )
    assert not isinstance(ldl.lap_solver.fallback, NLPSolver)  # built only when needed
    original, ldl.lap_solver.function = ldl.lap_solver.function, failing
    try:
        lap = ldl.solve(theta)
    finally:
        ldl.lap_solver.function = original
    assert lap.success
    assert lap.lap_time_s == mumps.solve(theta).lap_time_s
    assert isinstance(ldl.lap_solver.fallback, NLPSolver)
    assert ldl.lap_solver.fallback.function.stats()["iter_count"] == mumps.solve(theta).iterations


def test_unknown_linear_solver_is_refused():
    with pytest.raises(ValueError, match="unknown linear_solver 'ma57'"):
        LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, linear_solver="ma57"))


def test_without_a_cxx_compiler_auto_uses_mumps_with_a_warning_and_ldl_raises(monkeypatch):
    monkeypatch.setattr(compiling_module, "cxx_compiler", lambda: None)
    with pytest.warns(RuntimeWarning, match="no C\\+\\+ compiler found"):
        planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP))
    assert planner.linear_solver == "mumps"
    assert planner.solve([-1.0, -1.0, -1.0, -2.0, -2.0]).success
    with pytest.raises(CompileError, match="no C\\+\\+ compiler found"):
        LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, linear_solver="ldl"))


@needs_cxx
def test_ldl_and_mumps_drive_the_same_closed_loop_with_ipopt_windows():
    track, theta = Track.handling_course(), np.array([-2.0, -1.0, -1.0, -2.0, -1.0])
    laps = [
        LapPlanner(track, PlannerSettings(step_m=STEP, solver="ipopt", linear_solver=name)).closed_loop(theta)
        for name in ("ldl", "mumps")
    ]
    assert laps[0].success and laps[1].success
    assert laps[0].iterations == laps[1].iterations
    assert laps[0].lap_time_s == pytest.approx(laps[1].lap_time_s, rel=1e-12)
    np.testing.assert_allclose(laps[0].df.v, laps[1].df.v, rtol=1e-9)
