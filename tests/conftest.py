"""Shared helpers for the uwsim test suite."""

import os
from dataclasses import dataclass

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


@dataclass(frozen=True)
class ClosedLoop:
    """Per control step k of :func:`closed_loop`: what the controller saw (t[k], eta_in[k]), what it
    said (statuses[k], extras[k], predicted_eta[k]: its plan's (N+1, 6) node poses, or None) and the
    state after the step (eta[k], nu[k])."""

    t: np.ndarray  # (n,) s
    eta_in: np.ndarray  # (n, 6) NED m, ZYX rad
    statuses: list
    extras: list
    predicted_eta: list
    eta: np.ndarray  # (n, 6)
    nu: np.ndarray  # (n, 6) FRD m/s, rad/s


def closed_loop(sim, ctrl, steps: int, substeps: int = 10) -> ClosedLoop:
    """``steps`` control steps of a reset Simulator: ctrl(t, eta, nu)'s body wrench held over
    ``substeps`` physics steps each."""
    t, eta_in, statuses, extras, predicted, eta, nu = [], [], [], [], [], [], []
    for _ in range(steps):
        t.append(sim.time)
        eta_in.append(sim.eta)
        cmd, info = ctrl(t[-1], eta_in[-1].copy(), sim.nu)
        statuses.append(info.status)
        extras.append(info.extra)
        predicted.append(info.predicted_eta)
        assert cmd.actuators is None, "closed_loop flies body wrenches only"
        sim.apply_body_wrench(cmd.wrench_b)
        sim.step(substeps)
        eta.append(sim.eta)
        nu.append(sim.nu)
    return ClosedLoop(np.array(t), np.array(eta_in), statuses, extras, predicted, np.array(eta), np.array(nu))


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
