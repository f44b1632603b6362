import os

import casadi as ca
import numpy as np
import pytest

from planner import LapPlanner, PlannerSettings, Track
from planner.ocp import compiling as compiling_module
from planner.ocp import lap_planner as simulate_module
from planner.ocp.compiling import CompileError, c_compiler, compile_functions
from planner.ocp.derivatives import ORACLE_DERIVATIVES, compiled_oracle, lap_derivatives
from planner.ocp.horizon_ocp import HorizonOCP
from planner.ocp.lap_ocp import LapOCP
from planner.ocp.solver import FATROP_OPTIONS, IPOPT_OPTIONS

STEP = 20.0
#: CI installs gcc and sets PKPBO_REQUIRE_COMPILER, so these never skip there.
needs_compiler = pytest.mark.skipif(
    c_compiler() is None and not os.environ.get("PKPBO_REQUIRE_COMPILER"), reason="no C compiler on this machine"
)


@pytest.fixture(scope="module")
def ocp():
    return LapOCP(Track.handling_course(), step_m=STEP)


@pytest.fixture(scope="module")
def casadi_oracle(ocp):
    r"""CasADi's own derivatives of the whole lap NLP (what ``nlpsol`` generates)."""
    return ca.nlpsol("reference", "ipopt", ocp.nlp, {**IPOPT_OPTIONS, "ipopt.max_iter": 0})


@pytest.fixture(scope="module")
def compiled(ocp):
    return lap_derivatives(ocp.node_function, ocp.n, ocp.node_kappa_ref, ocp.grid.h)


def _point(ocp, seed):
    rng = np.random.default_rng(seed)
    x = ocp.initial_guess.ravel(order="F") * (1 + 0.1 * rng.standard_normal(ocp.lbx.size))
    return x, rng.uniform(-3.0, 1.0, 5), rng.standard_normal(ocp.lbg.size), rng.uniform(0.5, 2.0)


def _dense(value):
    return np.asarray(ca.densify(ca.DM(value)))


@needs_compiler
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_derivatives_equal_casadis_own(ocp, casadi_oracle, compiled, seed):
    x, theta, lam_g, lam_f = _point(ocp, seed)
    for name, option, args in [
        ("nlp_grad_f", "grad_f", (x, theta)),
        ("nlp_jac_g", "jac_g", (x, theta)),
        ("nlp_hess_l", "hess_lag", (x, theta, lam_f, lam_g)),
    ]:
        expected = casadi_oracle.get_function(name)(*args)
        got = compiled[option](*args)
        expected = expected if isinstance(expected, (list, tuple)) else [expected]
        got = got if isinstance(got, (list, tuple)) else [got]
        for want, have in zip(expected, got):
            want, have = _dense(want), _dense(have)
            assert have.shape == want.shape, name
            np.testing.assert_allclose(have, want, rtol=1e-10, atol=1e-9 * max(1.0, np.abs(want).max()))


@needs_compiler
def test_compiled_hessian_is_the_upper_triangle(ocp, compiled):
    x, theta, lam_g, lam_f = _point(ocp, 2)
    hessian = ca.DM(compiled["hess_lag"](x, theta, lam_f, lam_g))
    rows, cols = hessian.sparsity().get_triplet()
    assert np.all(np.asarray(rows) <= np.asarray(cols))


@needs_compiler
def test_compiled_and_symbolic_planners_plan_the_same_lap():
    track = Track.handling_course()
    symbolic = LapPlanner(track, PlannerSettings(step_m=STEP, derivatives="symbolic"))
    compiled = LapPlanner(track, PlannerSettings(step_m=STEP, derivatives="compiled"))
    assert (symbolic.derivatives, compiled.derivatives) == ("symbolic", "compiled")
    for theta in ([-1.0, -1.0, -1.0, -2.0, -2.0], [1.0, -3.0, 1.0, -3.0, 1.0]):
        a, b = symbolic.solve(theta), compiled.solve(theta)
        assert a.iterations == b.iterations
        assert b.lap_time_s == pytest.approx(a.lap_time_s, rel=1e-9)
        np.testing.assert_allclose(b.df.v, a.df.v, atol=1e-7)


def test_unknown_derivatives_are_refused():
    with pytest.raises(ValueError, match="unknown derivatives 'jit'"):
        LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, derivatives="jit"))


def test_without_a_compiler_auto_falls_back_with_a_warning_and_compiled_raises(monkeypatch):
    monkeypatch.setattr(compiling_module, "c_compiler", lambda: None)
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP))
    assert planner.derivatives == "symbolic"
    assert planner.solve([-1.0, -1.0, -1.0, -2.0, -2.0]).success
    with pytest.raises(CompileError, match="no C compiler found"):
        LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, derivatives="compiled"))


def test_a_failing_compiler_is_reported_with_its_output(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "false")
    function = ca.Function("twice", [x := ca.SX.sym("x")], [2 * x])
    with pytest.raises(CompileError, match="false exited with 1"):
        compile_functions([function], tmp_path)
    assert list(tmp_path.iterdir()) == []  # no half-written library is left behind


@needs_compiler
def test_a_compiled_library_is_reused_not_recompiled(monkeypatch, tmp_path):
    function = ca.Function("thrice", [x := ca.SX.sym("x")], [3 * x])
    assert float(compile_functions([function], tmp_path)["thrice"](2.0)) == 6.0
    libraries = list(tmp_path.glob("*.so"))
    assert len(libraries) == 1

    def no_compiling(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(compiling_module, "_compile", no_compiling)
    assert float(compile_functions([function], tmp_path)["thrice"](4.0)) == 12.0
    other = ca.Function("thrice", [x], [3 * x + 1])
    with pytest.raises(AssertionError, match="compiled again"):
        compile_functions([other], tmp_path)


def test_an_unwritable_cache_folder_is_a_compile_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "true")  # found, and never run: writing fails first
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    function = ca.Function("once", [x := ca.SX.sym("x")], [x])
    with pytest.raises(CompileError, match="cannot write the compiled library"):
        compile_functions([function], blocked / "compiled")


@needs_compiler
def test_compiled_oracle_equals_casadis_own(tmp_path):
    window = HorizonOCP(8, 20.0)
    solver = ca.nlpsol(
        "window",
        "fatrop",
        window.nlp,
        {**FATROP_OPTIONS, "structure_detection": "auto", "equality": [bool(e) for e in window.is_equality]},
    )
    compiled = compiled_oracle(solver, tmp_path)
    assert sorted(compiled) == sorted(ORACLE_DERIVATIVES)
    rng = np.random.default_rng(0)
    for name in ORACLE_DERIVATIVES:
        own = solver.get_function(name)
        inputs = [rng.uniform(0.5, 2.0, own.size_in(i)) for i in range(own.n_in())]
        for a, b in zip(
            own(*inputs) if own.n_out() > 1 else [own(*inputs)],
            compiled[name](*inputs) if own.n_out() > 1 else [compiled[name](*inputs)],
        ):
            assert a.sparsity() == b.sparsity()
            np.testing.assert_allclose(_dense(b), _dense(a), rtol=1e-13, atol=1e-13)


@needs_compiler
@pytest.mark.parametrize("solver", ["fatrop", "ipopt"])
def test_compiled_and_symbolic_planners_drive_the_same_closed_loop(solver, monkeypatch):
    compiles = []
    monkeypatch.setattr(simulate_module, "compiled_oracle", lambda f: compiles.append(f) or compiled_oracle(f))
    track, theta = Track.handling_course(), np.array([-2.0, -1.0, -1.0, -2.0, -1.0])
    symbolic = LapPlanner(track, PlannerSettings(step_m=STEP, solver=solver, derivatives="symbolic")).closed_loop(theta)
    assert compiles == []
    compiled = LapPlanner(track, PlannerSettings(step_m=STEP, solver=solver, derivatives="compiled")).closed_loop(theta)
    assert len(compiles) == 1  # the window solver's, once
    assert symbolic.success and compiled.success
    assert compiled.iterations == symbolic.iterations
    assert compiled.lap_time_s == pytest.approx(symbolic.lap_time_s, rel=1e-9)
    np.testing.assert_allclose(compiled.df.v, symbolic.df.v, atol=1e-7)


@needs_compiler
def test_a_window_that_does_not_compile_is_differentiated_symbolically_or_raises(monkeypatch):
    def no_compiling(solver, cache_dir=None):
        raise CompileError("gcc ran out of memory")

    theta = np.array([-2.0, -1.0, -1.0, -2.0, -1.0])
    auto = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP))
    compiled = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, derivatives="compiled"))
    monkeypatch.setattr(simulate_module, "compiled_oracle", no_compiling)
    with pytest.warns(RuntimeWarning, match="windows are differentiated symbolically"):
        assert auto.closed_loop(theta).success
    with pytest.raises(CompileError, match="out of memory"):
        compiled.closed_loop(theta)
