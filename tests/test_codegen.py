"""CasADi code generation (uwsim.controllers.codegen) and the compiled linear MPC model.

The compiled function and CasADi's own evaluation of it must agree to rounding (1e-12
relative), and the symbolic exact ZOH (scaling and squaring, Taylor order 15) agrees with
scipy's expm (Pade 13) to 1e-12 relative: both are accurate to a few ulps of these
matrices (norms O(1-10)).
"""

import numpy as np
import pytest

from uwsim import load_params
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
