"""The condensed linear MPC QP against the sparse one (same problem, states eliminated).

Random well-posed problems: Ad with spectral radius about 1, dense Bd, diagonal
weights, box, rate and soft state bounds (active or not), one model or one per
stage, optional structural masks. Both problems are solved with OSQP at
eps_abs = eps_rel = 1e-9 with polishing. Tolerances, in scaled inputs (U / u_scale,
entries O(1)): the residual bound 1e-9 (times the data's size, O(10)) over the
smallest curvature of these problems (H >= Rb, R's diagonal >= 0.1 times
u_scale^2 >= 0.25, so >= 0.025) bounds the error of each solution by ~1e-6
without polishing, less with it (measured: at most 1e-8); bound 1e-6.
States and costs follow from the inputs through the model: 1e-6 relative to
their size.
"""

import numpy as np
import osqp
import pytest
import scipy.linalg

from uwsim.controllers.condensed_qp import CondensedMPCProblem
from uwsim.controllers.linear_mpc import LinearMPCProblem, condensed_solution

TIGHT = dict(eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=200000)
U_TOL = 1e-6  # in units of u_scale (see the module docstring)
REL_TOL = 1e-6


def make_case(seed, nx, nu, N, *, soft=True, rate=True, active=True, per_stage=False, masks=False,
              dense_terminal=False):
    """(construction kwargs, update args) of a random linear MPC problem."""
    rng = np.random.default_rng(seed)
    Ad_mask = Bd_mask = None
    A = scipy.linalg.expm(0.3 / np.sqrt(nx) * rng.standard_normal((nx, nx)))  # a discretized system
    if masks:
        Ad_mask = (rng.random((nx, nx)) < 0.4) | np.eye(nx, dtype=bool)
        Bd_mask = rng.random((nx, nu)) < 0.5
        Bd_mask[rng.integers(nx, size=nu), np.arange(nu)] = True
        A = A * Ad_mask
    A *= rng.uniform(0.95, 1.01) / np.abs(np.linalg.eigvals(A)).max()
    B = 0.3 * rng.standard_normal((nx, nu))
    if masks:
        B = B * Bd_mask
    c = 0.1 * rng.standard_normal(nx)
    if per_stage:
        Ad = [A + 0.02 * rng.standard_normal((nx, nx)) * (1 if Ad_mask is None else Ad_mask) for _ in range(N)]
        Bd = [B * rng.uniform(0.8, 1.2) for _ in range(N)]
        cd = [c + 0.02 * rng.standard_normal(nx) for _ in range(N)]
    else:
        Ad, Bd, cd = A, B, c
    if masks:  # values outside the masks are ignored by both formulations
        noise_A = rng.standard_normal((nx, nx)) * ~Ad_mask
        noise_B = rng.standard_normal((nx, nu)) * ~Bd_mask
        Ad = [a + noise_A for a in Ad] if per_stage else Ad + noise_A
        Bd = [b + noise_B for b in Bd] if per_stage else Bd + noise_B
    Q = rng.uniform(0.1, 1.0, nx)
    Q[rng.integers(nx)] = 0.0
    R = rng.uniform(0.1, 1.0, nu)
    Rd = rng.uniform(0.0, 0.5, nu)
    if dense_terminal:
        G = rng.standard_normal((nx, nx))
        P = G @ G.T / nx + np.diag(Q)
    else:
        P = 2 * Q
    bound = rng.uniform(0.5, 1.5, nu) * (1.0 if active else 20.0)
    u_min, u_max = -bound * rng.uniform(0.5, 1.0, nu), bound
    du_max = 0.3 * bound if rate else None
    soft_bounds = []
    if soft:
        i, j = rng.choice(nx, 2, replace=False)
        width = 0.8 if active else 50.0
        soft_bounds = [(int(i), -width, width), (int(j), -np.inf, width)]
    x0 = rng.standard_normal(nx) * (1.0 if active else 0.3)
    x_ref = 0.5 * rng.standard_normal((N + 1, nx)) if per_stage else 0.5 * rng.standard_normal(nx)
    u_ref = 0.1 * rng.standard_normal(nu)
    u_prev = rng.uniform(u_min, u_max) if active else 0.1 * rng.standard_normal(nu)
    kwargs = dict(nx=nx, nu=nu, N=N, Q=Q, R=R, P=P, Rd=Rd, u_min=u_min, u_max=u_max, du_max=du_max,
                  soft=soft_bounds, slack_l2=100.0, slack_l1=10.0, Ad_mask=Ad_mask, Bd_mask=Bd_mask)
    return kwargs, (Ad, Bd, cd, x0, x_ref, u_ref, u_prev)


def both(kwargs, settings=TIGHT):
    return (LinearMPCProblem(**kwargs, osqp_settings=settings),
            CondensedMPCProblem(**kwargs, osqp_settings=settings))


def assert_same(sparse_sol, condensed_sol, u_scale):
    assert sparse_sol.ok and condensed_sol.ok, (sparse_sol.status, condensed_sol.status)
    np.testing.assert_allclose(condensed_sol.u / u_scale, sparse_sol.u / u_scale, rtol=0, atol=U_TOL)
    x_size = max(1.0, np.abs(sparse_sol.x).max())
    np.testing.assert_allclose(condensed_sol.x, sparse_sol.x, rtol=0, atol=REL_TOL * x_size)
    assert condensed_sol.cost == pytest.approx(sparse_sol.cost, rel=REL_TOL, abs=1e-9)
    assert condensed_sol.slack_max == pytest.approx(sparse_sol.slack_max, abs=1e-6)


def stage(v, k):
    return v[k] if isinstance(v, list) else v


CASES = [  # (seed, nx, nu, N, options)
    (0, 6, 3, 5, dict()),
    (1, 8, 4, 12, dict(active=False)),
    (2, 12, 5, 20, dict()),
    (3, 10, 6, 15, dict(soft=False)),
    (4, 7, 3, 10, dict(rate=False)),
    (5, 9, 4, 8, dict(per_stage=True)),
    (6, 12, 6, 20, dict(per_stage=True, active=False)),
    (7, 11, 5, 16, dict(masks=True)),
    (8, 12, 5, 20, dict(masks=True, per_stage=True)),
    (9, 8, 3, 10, dict(dense_terminal=True)),
    (10, 6, 3, 1, dict()),
]


@pytest.mark.parametrize("seed, nx, nu, N, options", CASES)
def test_same_solution_as_sparse(seed, nx, nu, N, options):
    """Same U, predicted X, cost (objective with its constant) and largest slack as LinearMPCProblem."""
    kwargs, args = make_case(seed, nx, nu, N, **options)
    sparse, condensed = both(kwargs)
    for qp in (sparse, condensed):
        qp.update(*args)
    s, c = sparse.solve(), condensed.solve()
    assert_same(s, c, sparse.u_scale)
    # the prediction is the model's rollout of the inputs
    Ad, Bd, cd, x0 = args[:4]
    mA = np.ones((nx, nx), bool) if kwargs["Ad_mask"] is None else kwargs["Ad_mask"]
    mB = np.ones((nx, nu), bool) if kwargs["Bd_mask"] is None else kwargs["Bd_mask"]
    x = np.array(x0, float)
    for k in range(N):
        x = (stage(Ad, k) * mA) @ x + (stage(Bd, k) * mB) @ c.u[k] + stage(cd, k)
        np.testing.assert_allclose(c.x[k + 1], x, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(x).max()))


@pytest.mark.parametrize("per_stage_ref", [False, True])
def test_unconstrained_equals_closed_form(per_stage_ref):
    """No bounds: the condensed QP's optimum is condensed_solution's normal-equation solve H U = -g."""
    kwargs, (Ad, Bd, cd, x0, x_ref, u_ref, u_prev) = make_case(11, 10, 4, 15, soft=False, rate=False)
    kwargs.update(u_min=None, u_max=None)
    if per_stage_ref:
        x_ref = np.random.default_rng(12).standard_normal((16, 10))
    qp = CondensedMPCProblem(**kwargs, osqp_settings=TIGHT)
    qp.update(Ad, Bd, cd, x0, x_ref, u_ref, u_prev)
    sol = qp.solve()
    U = condensed_solution(Ad, Bd, cd, x0, kwargs["Q"], kwargs["R"], kwargs["P"], x_ref, u_ref, 15,
                           Rd=kwargs["Rd"], u_prev=u_prev)
    assert sol.ok
    np.testing.assert_allclose(sol.u, U, rtol=0, atol=U_TOL * np.abs(U).max())


@pytest.mark.parametrize("per_stage", [False, True])
def test_sequence_of_models_without_setting_up_again(per_stage, monkeypatch):
    """update + solve over a drifting model: never set up again, equal to the sparse problem every step."""
    kwargs, (Ad, Bd, cd, x0, x_ref, u_ref, u_prev) = make_case(13, 9, 4, 12, per_stage=per_stage)
    sparse, condensed = both(kwargs)
    setups = []
    original_setup = osqp.OSQP.setup
    monkeypatch.setattr(osqp.OSQP, "setup", lambda self, *a, **k: setups.append(1) or original_setup(self, *a, **k))
    rng = np.random.default_rng(14)
    x, u = np.array(x0, float), np.array(u_prev, float)
    for step in range(12):
        drift = 1.0 + 0.03 * np.sin(step)
        Ad_k = [a * drift for a in Ad] if per_stage else Ad * drift
        Bd_k = [b * (2 - drift) for b in Bd] if per_stage else Bd * (2 - drift)
        for qp in (sparse, condensed):
            qp.update(Ad_k, Bd_k, cd, x, x_ref, u_ref, u)
        s, c = sparse.solve(), condensed.solve()
        assert_same(s, c, sparse.u_scale)
        u = c.u[0]
        x = c.x[1] + 0.05 * rng.standard_normal(x.size)
    assert setups == []
    assert condensed.setup_count == 1


def test_update_without_matrices_keeps_the_old_model():
    """update_matrices=False: the previous Ad, Bd stay (so H and A), the new cd and x0 enter."""
    kwargs, (Ad, Bd, cd, x0, x_ref, u_ref, u_prev) = make_case(18, 8, 3, 10)
    Ad2, Bd2, cd2 = 0.9 * Ad, 1.3 * Bd, cd + 0.3
    x02 = x0 + 0.5
    sparse, condensed = both(kwargs)
    for qp in (sparse, condensed):
        qp.update(Ad, Bd, cd, x0, x_ref, u_ref, u_prev)
        qp.solve()
        qp.update(Ad2, Bd2, cd2, x02, x_ref, u_ref, u_prev, update_matrices=False)
    s, c = sparse.solve(), condensed.solve()
    assert_same(s, c, sparse.u_scale)
    old_model = CondensedMPCProblem(**kwargs, osqp_settings=TIGHT)
    old_model.update(Ad, Bd, cd2, x02, x_ref, u_ref, u_prev)
    assert_same(old_model.solve(), c, sparse.u_scale)
    new_model = CondensedMPCProblem(**kwargs, osqp_settings=TIGHT)
    new_model.update(Ad2, Bd2, cd2, x02, x_ref, u_ref, u_prev)
    assert np.abs(new_model.solve().u - c.u).max() > 1e-3


def test_terminal_weight_change():
    """set_terminal_weight (a dense P_N), then an update with and one without new matrices."""
    kwargs, args = make_case(16, 8, 3, 10, dense_terminal=True)
    sparse, condensed = both(kwargs)
    P_N = kwargs["P"] + np.diag(np.linspace(1.0, 3.0, 8))
    for update_matrices in (True, False):
        for qp in (sparse, condensed):
            qp.set_terminal_weight(P_N)
            qp.update(*args, update_matrices=update_matrices)
        assert_same(sparse.solve(), condensed.solve(), sparse.u_scale)
        P_N = 0.5 * P_N


def test_active_bounds_are_respected():
    """Box, rate (first move against u_prev) and soft bounds hold to the solver's tolerance, and are active."""
    nx, nu, N = 10, 4, 15
    kwargs, args = make_case(20, nx, nu, N)
    qp = CondensedMPCProblem(**kwargs, osqp_settings=TIGHT)
    qp.update(*args)
    sol = qp.solve()
    assert sol.ok
    tol = 1e-7 * qp.u_scale
    u_prev = args[-1]
    du = np.diff(np.vstack([u_prev, sol.u]), axis=0)
    assert np.all(sol.u >= kwargs["u_min"] - tol) and np.all(sol.u <= kwargs["u_max"] + tol)
    assert np.all(np.abs(du) <= kwargs["du_max"] + tol)
    box_active = np.isclose(sol.u, kwargs["u_min"], atol=1e-6) | np.isclose(sol.u, kwargs["u_max"], atol=1e-6)
    rate_active = np.isclose(np.abs(du), kwargs["du_max"], atol=1e-6)
    assert box_active.any() and rate_active.any()
    for i, lo, hi in kwargs["soft"]:
        violation = np.maximum(lo - sol.x[1:, i], sol.x[1:, i] - hi)
        assert violation.max() <= sol.slack_max + 1e-7
    assert sol.slack_max > 1e-3  # the soft bounds are violated, at a price


@pytest.mark.parametrize("seed, nx, nu, N, options", CASES[:9])
def test_default_settings_agree_with_the_tight_solution(seed, nx, nu, N, options):
    """The class's default OSQP settings (eps 1e-5, no OSQP scaling) solve these problems too.

    Bound 5e-4 of u_scale: OSQP at eps 1e-5 stops within ~1e-4 of the optimum on these
    problems (measured up to 7e-5, the sparse problem at its defaults alike).
    """
    kwargs, args = make_case(seed, nx, nu, N, **options)
    tight = CondensedMPCProblem(**kwargs, osqp_settings=TIGHT)
    default = CondensedMPCProblem(**kwargs)
    for qp in (tight, default):
        qp.update(*args)
    t, d = tight.solve(), default.solve()
    assert d.status == "solved"
    np.testing.assert_allclose(d.u / tight.u_scale, t.u / tight.u_scale, rtol=0, atol=5e-4)


def test_indefinite_state_weight_is_rejected():
    with pytest.raises(ValueError, match="positive semidefinite"):
        CondensedMPCProblem(3, 1, 5, np.diag([1.0, -1.0, 1.0]), [1.0], np.eye(3))


@pytest.mark.parametrize("qp_solver", ["daqp", "proxsuite"])
@pytest.mark.parametrize("seed, nx, nu, N, options", [CASES[0], CASES[2], CASES[5], CASES[7]])
def test_dense_solvers_give_the_sparse_solution(qp_solver, seed, nx, nu, N, options):
    """The dense solvers on the condensed problem: the tight sparse solution within the
    module's tolerances (DAQP is exact to its 1e-6 primal tolerance, proxsuite runs at 1e-9).
    PIQP (benchmarks only) is left out: on case 2 it stops 5e-5 of u_scale from the optimum
    even at tolerances 1e-9 (measured)."""
    kwargs, args = make_case(seed, nx, nu, N, **options)
    sparse = LinearMPCProblem(**kwargs, osqp_settings=TIGHT)
    dense = CondensedMPCProblem(**kwargs, qp_solver=qp_solver)
    for qp in (sparse, dense):
        qp.update(*args)
    assert_same(sparse.solve(), dense.solve(), sparse.u_scale)


LTI_CASES = [c for c in CASES if not c[4].get("per_stage")]


def assert_same_qp(a, b):
    """The QP data of two CondensedMPCProblems to rounding: H, q and the cost constant within
    1e-12 of their largest entries (both sum the same N float64 products per entry in another
    order: a few hundred eps), the bounds and A's soft rows likewise."""
    def close(x, y):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()))
    close(a._H, b._H)
    close(a._q, b._q)
    close(a._Px, b._Px)
    close(a._Ax, b._Ax)
    for x, y in ((a._l, b._l), (a._u, b._u)):
        finite = np.isfinite(y)
        np.testing.assert_array_equal(np.isfinite(x), finite)
        close(x[finite], y[finite])
    assert a._cost_constant == pytest.approx(b._cost_constant, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("qp_solver", ["osqp", "daqp"])
@pytest.mark.parametrize("seed, nx, nu, N, options", LTI_CASES)
def test_compiled_condensing_equals_numpy(qp_solver, seed, nx, nu, N, options):
    """One model for the horizon: the compiled condensing (C, or CasADi where no compiler)
    writes the same QP as the numpy path, to rounding, on a new model, then on new x0, cd and
    reference (one per stage) with the model kept (the condensing without H), after a new
    terminal weight (H again), and on another model; so the solutions agree (the dense
    solver's to 1e-9 of u_scale, OSQP's at TIGHT to its 1e-6, the module's bound)."""
    kwargs, (Ad, Bd, cd, x0, x_ref, u_ref, u_prev) = make_case(seed, nx, nu, N, **options)
    settings = dict(qp_solver=qp_solver, osqp_settings=TIGHT)
    compiled = CondensedMPCProblem(**kwargs, **settings, codegen=True)
    numpy_path = CondensedMPCProblem(**kwargs, **settings)
    trajectory = np.linspace(0.0, 1.0, N + 1)[:, None] * x_ref  # a reference per stage
    steps = [(Ad, Bd, cd, x0, x_ref, True), (Ad, Bd, cd + 0.1, x0 - 0.2, trajectory, False),
             (Ad, Bd, cd, x0 + 0.3, x_ref, False), (0.9 * Ad, Bd, cd, x0, trajectory, True)]
    for k, (Ad_k, Bd_k, cd_k, x0_k, x_ref_k, new_model) in enumerate(steps):
        if k == 2:
            for qp in (compiled, numpy_path):
                qp.set_terminal_weight(2.0 * kwargs["P"])
        for qp in (compiled, numpy_path):
            qp.update(Ad_k, Bd_k, cd_k, x0_k, x_ref_k, u_ref, u_prev, update_matrices=new_model)
        assert compiled.condensing_path in ("compiled", "casadi") and numpy_path.condensing_path == "numpy"
        assert_same_qp(compiled, numpy_path)
        a, b = compiled.solve(), numpy_path.solve()
        tol = 1e-9 if qp_solver == "daqp" else U_TOL
        np.testing.assert_allclose(a.u / compiled.u_scale, b.u / compiled.u_scale, rtol=0, atol=tol)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=tol * max(1.0, np.abs(b.x).max()))
        assert a.cost == pytest.approx(b.cost, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("seed, nx, nu, N, options", LTI_CASES)
def test_toeplitz_hessian_equals_the_product(seed, nx, nu, N, options):
    """One model for the horizon: H from Su's block Toeplitz structure (_hessian_lti) equals
    the general Y' Y (Y = blkdiag(F_k) Su) to rounding: both sum the same N products of
    float64 blocks, so they agree to a few hundred eps of H's largest entry (1e-12 here)."""
    kwargs, args = make_case(seed, nx, nu, N, **options)
    structured, product = CondensedMPCProblem(**kwargs), CondensedMPCProblem(**kwargs)
    product.structured_hessian = False
    for qp in (structured, product):
        qp.update(*args)
    scale = max(1.0, np.abs(product._H).max())
    assert np.abs(product._H).max() > 0
    np.testing.assert_allclose(structured._H, product._H, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(structured._Px[structured._nPu:], product._Px[product._nPu:])


def test_unknown_qp_solver_is_refused():
    kwargs, _ = make_case(0, 6, 3, 5)
    with pytest.raises(ValueError, match="qp_solver"):
        CondensedMPCProblem(**kwargs, qp_solver="nope")


def test_compiled_condensing_leaves_model_sequences_to_numpy():
    """With codegen, a model per stage takes the numpy path (same solution as without codegen); an
    update keeping that model stays there, and a kept compiled model refuses a cd per stage."""
    kwargs, args = make_case(5, 9, 4, 8, per_stage=True)
    compiled = CondensedMPCProblem(**kwargs, qp_solver="daqp", codegen=True)
    numpy_path = CondensedMPCProblem(**kwargs, qp_solver="daqp")
    for update_matrices in (True, False):
        for qp in (compiled, numpy_path):
            qp.update(*args, update_matrices=update_matrices)
        assert compiled.condensing_path == "numpy"
        assert_same_qp(compiled, numpy_path)
    Ad, Bd, cd = args[0][0], args[1][0], args[2]
    compiled.update(Ad, Bd, cd[0], *args[3:])
    assert compiled.condensing_path in ("compiled", "casadi")
    with pytest.raises(ValueError, match="one cd"):
        compiled.update(Ad, Bd, cd, *args[3:], update_matrices=False)


def test_condensing_without_a_compiler_is_casadis(monkeypatch):
    """UWSIM_NO_CODEGEN (as without a C compiler): CasADi evaluates the same condensing functions,
    the path says so, and the QP is the numpy path's to rounding."""
    from uwsim.controllers import condensed_qp

    monkeypatch.setenv("UWSIM_NO_CODEGEN", "1")
    condensed_qp._condensing_builds.cache_clear()
    try:
        kwargs, args = make_case(9, 8, 3, 10, dense_terminal=True)
        casadi_path = CondensedMPCProblem(**kwargs, qp_solver="daqp", codegen=True)
        numpy_path = CondensedMPCProblem(**kwargs, qp_solver="daqp")
        for qp in (casadi_path, numpy_path):
            qp.update(*args)
        assert casadi_path.condensing_path == "casadi"
        assert_same_qp(casadi_path, numpy_path)
        np.testing.assert_allclose(casadi_path.solve().x, numpy_path.solve().x, rtol=0, atol=1e-9)
    finally:
        condensed_qp._condensing_builds.cache_clear()
