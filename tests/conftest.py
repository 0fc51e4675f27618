"""Shared helpers for the uwsim test suite."""

import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

os.environ.setdefault("MUJOCO_GL", "egl")

from uwsim.catalog import vehicle_names  # noqa: E402
from uwsim.dynamics.fossen import FossenModel  # noqa: E402
from uwsim.plant.pointmass import is_point_mass  # noqa: E402

VEHICLES = [v for v in vehicle_names() if not is_point_mass(v)]  # Fossen vehicles (not seed 001's point mass)


@pytest.fixture(params=VEHICLES)
def vehicle(request):
    return request.param


def neutral_ideal(params):
    """Overrides for an ideal fluid: no damping, neutral buoyancy, CB at the CG."""
    Z = np.zeros((6, 6))
    return {"D_l": Z, "D_q": Z, "volume": params.mass / params.rho, "r_b": params.r_g}


def reference_solution(params, eta0, nu0, tau, current, t_end, t_eval=None):
    """Fossen's equations integrated by DOP853 at rtol = atol = 1e-12 (error ~1e-11 over 10 s)."""
    f = FossenModel(params, tau, current)
    sol = solve_ivp(f, (0.0, t_end), f.state_from(eta0, nu0), method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=t_eval)
    assert sol.success, sol.message
    return sol


def rotation_angle(R_a, R_b):
    """Angle (rad) of the rotation R_a^T R_b: attitude error without Euler singularities."""
    R = R_a.T @ R_b
    vee = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.arctan2(np.linalg.norm(vee), (np.trace(R) - 1.0) / 2.0))


@pytest.fixture
def native_required():
    """The compiled code must build here: a failure, not a skip, unless UWSIM_NO_NATIVE says
    this machine has no compiler on purpose."""
    from uwsim.plant import native

    reason = native.unavailable_reason()
    if reason is None:
        return
    if os.environ.get("UWSIM_NO_NATIVE"):
        pytest.skip(f"UWSIM_NO_NATIVE is set and the compiled code is unavailable: {reason}")
    pytest.fail(f"compiled hydrodynamics unavailable: {reason} (set UWSIM_NO_NATIVE=1 to skip)")
