"""CasADi code generation (uwsim.controllers.codegen) and the compiled linear MPC model.

The compiled function and CasADi's own evaluation of it must agree to rounding (1e-12
relative), and the symbolic exact ZOH (scaling and squaring, Taylor order 15) agrees with
scipy's expm (Pade 13) to 1e-12 relative: both are accurate to a few ulps of these
matrices (norms O(1-10)).
"""

import casadi as ca
import numpy as np
import pytest

from uwsim import load_params
from uwsim.controllers import codegen
from uwsim.controllers.codegen import CompiledFunction, compile_function
from uwsim.dynamics.prediction import PredictionModel, discretize_zoh, model_parameters


@pytest.fixture(scope="module")
def model():
    return PredictionModel(load_params("lauv"))


def evaluate(f: CompiledFunction, *values):
    for buffer, value in zip(f.inputs, values):
        buffer[...] = value
    return [np.array(out) for out in f()]


def test_compiled_model_equals_casadi_and_scipy(model):
    rng = np.random.default_rng(3)
    fn = model.discrete_linearization_function(0.1)
    compiled, casadi_path = compile_function(fn), CompiledFunction(fn)
    assert casadi_path.path == "casadi"
    x = np.r_[1.0, -2.0, 5.0, 0.1, -0.05, 2.5, 1.6, 0.1, -0.05, 0.02, 0.03, 0.2]
    u, p = rng.standard_normal(6), model_parameters((0.2, -0.1, 0.0), d_b=rng.standard_normal(6))
    x_ref = x + 0.1 * rng.standard_normal(12)
    a = evaluate(compiled, x, u, p, x_ref)
    b = evaluate(casadi_path, x, u, p, x_ref)
    lin, u_ss = model.linearize_with_steady_input(x, u, p, x_ref)
    expected = (*discretize_zoh(lin.A, lin.B, lin.c, 0.1), u_ss)
    for got, other, want in zip(a, b, expected):
        scale = max(1.0, np.abs(want).max())
        np.testing.assert_allclose(got, other, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
    assert a[4][0] == pytest.approx(np.abs(lin.A).sum(axis=0).max() * 0.1)


def test_without_a_compiler_casadi_evaluates(monkeypatch, model):
    monkeypatch.setenv("UWSIM_NO_CODEGEN", "1")
    f = compile_function(model.discrete_linearization_function(0.1))
    assert f.path == "casadi" and "UWSIM_NO_CODEGEN" in f.reason


def scaled(factor: float) -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("scaled", [x], [factor * x])


@pytest.fixture
def codegen_cache(monkeypatch, tmp_path, native_required):
    """An empty cache in ``tmp_path``, code generation on (a C compiler is required as for the
    compiled plant: conftest's native_required)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("UWSIM_NO_CODEGEN", raising=False)
    return tmp_path / "uwsim"


def test_a_cached_library_is_loaded_without_generating_its_c(monkeypatch, codegen_cache):
    """The cache key is the function's serialization, not its C: a second process (here a second
    call, on an equal function built anew) loads the library and never runs the code generator."""
    first = compile_function(scaled(2.0))
    assert first.path == "compiled", first.reason
    monkeypatch.setattr(codegen, "generated_c", lambda fn: pytest.fail(f"C generated again for {fn.name()}"))
    again = compile_function(scaled(2.0))
    assert again.path == "compiled", again.reason
    assert evaluate(again, [1.0, -3.0])[0].tolist() == [2.0, -6.0]


def test_functions_that_differ_only_in_a_constant_get_their_own_libraries(codegen_cache):
    """Same name, same inputs, another constant: another key, another library, its own numbers
    (a key that missed the constant would load the first library and give 2x for 3x)."""
    twice, thrice = compile_function(scaled(2.0)), compile_function(scaled(3.0))
    assert twice.path == thrice.path == "compiled"
    assert evaluate(twice, [1.0, -3.0])[0].tolist() == [2.0, -6.0]
    assert evaluate(thrice, [1.0, -3.0])[0].tolist() == [3.0, -9.0]
    assert len(list(codegen_cache.glob("codegen-scaled-*.so"))) == 2
