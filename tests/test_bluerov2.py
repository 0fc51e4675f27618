"""BlueROV2 Heavy: the allocation matrix from its sites against the published thruster
geometry, and its published (near-neutral) buoyancy.

The reference matrix is built here from the published numbers alone
(shared/reference/bluerov2.md), not from the MJCF: the thruster positions of the Gazebo
model bluerov2_heavy (ROS body frame x forward, y left, z up) and the thrust directions
that ArduSub's SUB_FRAME_VECTORED_6DOF motor factors imply.
"""

import numpy as np

from uwsim import Simulator, load_params
from uwsim.plant.allocation import allocation_matrix

# Gazebo bluerov2_heavy thruster positions (m), ROS body frame (FLU)
POSITIONS_FLU = np.array([
    [0.14, -0.092, 0.0], [0.14, 0.092, 0.0], [-0.14, -0.092, 0.0], [-0.14, 0.092, 0.0],
    [0.118, -0.215, 0.064], [0.118, 0.215, 0.064], [-0.118, -0.215, 0.064], [-0.118, 0.215, 0.064],
])
# ArduSub AP_Motors6DOF, SUB_FRAME_VECTORED_6DOF: add_motor_raw_6dof(motor, roll, pitch, yaw,
# throttle, forward, lateral) for motors 1..8. ArduSub's body frame is FRD; throttle > 0 climbs.
ARDUSUB_FACTORS = np.array([
    # roll pitch yaw throttle forward lateral
    [0, 0, 1, 0, -1, 1],
    [0, 0, -1, 0, -1, -1],
    [0, 0, -1, 0, 1, 1],
    [0, 0, 1, 0, 1, -1],
    [1, -1, 0, -1, 0, 0],
    [-1, -1, 0, -1, 0, 0],
    [1, 1, 0, -1, 0, 0],
    [-1, 1, 0, -1, 0, 0],
], float)
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def published_allocation_matrix() -> np.ndarray:
    """6 x 8 FRD wrench [X, Y, Z, K, M, N] about the CG of +1 N of each thruster.

    Direction of a horizontal thruster's force: (forward, lateral) factors normalised, the
    45 deg of the vectored frame. A vertical thruster's force is along -throttle (FRD z is down).
    """
    columns = []
    for r_flu, (_, _, _, throttle, forward, lateral) in zip(POSITIONS_FLU, ARDUSUB_FACTORS):
        f = np.array([forward, lateral, -throttle])
        f /= np.linalg.norm(f)
        r = FLU_TO_FRD @ r_flu
        columns.append(np.concatenate([f, np.cross(r, f)]))
    return np.column_stack(columns)


def test_allocation_matrix_from_the_sites_is_the_published_geometry():
    """The sites reproduce the published positions (mm, as printed) and ArduSub's directions
    (cos 45 deg written to 5 decimals in the MJCF: 0.70711, 3e-6 off), so the matrices agree to
    5e-6; every nonzero roll, pitch and yaw entry has the sign of ArduSub's factor for that
    motor (the factors were not used for the moments above: the signs check the positions),
    and the matrix has full rank 6."""
    B = allocation_matrix(Simulator("bluerov2").actuators)
    B_pub = published_allocation_matrix()
    np.testing.assert_allclose(B, B_pub, atol=5e-6, rtol=0)
    roll, pitch, yaw = ARDUSUB_FACTORS[:, 0], ARDUSUB_FACTORS[:, 1], ARDUSUB_FACTORS[:, 2]
    for row, factor in ((3, roll), (4, pitch), (5, yaw)):
        moves = factor != 0
        np.testing.assert_array_equal(np.sign(B[row, moves]), factor[moves])
        assert np.abs(B[row, ~moves]).max() < 1e-12
    assert np.linalg.matrix_rank(B) == 6
    # yaw arm of a horizontal thruster: cos 45 (0.14 + 0.092) = 0.16405 m
    np.testing.assert_allclose(np.abs(B[5, :4]), np.sqrt(0.5) * 0.232, rtol=5e-6)


def test_buoyancy_is_the_published_near_neutral_value():
    """von Benzon et al. (2022): m = 13.5 kg, V = 0.0134 m^3, rho = 1000 kg/m^3, g = 9.82:
    W = 132.57 N, B = 131.588 N, 0.98 N heavy (0.74 % of W); CB 1 cm above the CG."""
    p = load_params("bluerov2")
    assert p.W == 13.5 * 9.82 and p.B == 1000.0 * 0.0134 * 9.82
    assert abs(p.B - p.W) / p.W < 0.0075
    np.testing.assert_array_equal(p.r_b - p.r_g, [0.0, 0.0, -0.01])
