"""The planner's score written again: the position block of the inverse, not a Schur
complement. C = N⁻¹ (casadi's solve of N X = I), σ = σb sqrt(λmax(C_pp)) and radius
σb sqrt(tr C_pp) from the 2×2's closed-form eigenvalue; S = C_pp⁻¹ (solved); the sensor
pose's information N_s = Jᵀ N J as the product, and tr((N_s⁻¹)_pp)."""

import casadi as ca


def _matrix(entries):
    n00, n01, n02, n11, n12, n22 = (entries[k] for k in range(6))
    return ca.vertcat(ca.horzcat(n00, n01, n02), ca.horzcat(n01, n11, n12), ca.horzcat(n02, n12, n22))


def _position_block(n):
    return ca.solve(n, ca.SX.eye(3))[:2, :2]


def position_sigma(information, to_robot, bearing_sigma):
    n = _matrix(information)
    c = _position_block(n)
    a, b, d = c[0, 0], c[0, 1], c[1, 1]
    largest = (a + d) / 2 + ca.sqrt((a - d) ** 2 / 4 + b * b)
    s = ca.solve(c, ca.SX.eye(2))
    j = ca.vertcat(ca.horzcat(1, 0, to_robot[0]), ca.horzcat(0, 1, to_robot[1]), ca.horzcat(0, 0, 1))
    sensor = _position_block(j.T @ n @ j)
    return {
        "schur": ca.vertcat(s[0, 0], s[0, 1], s[1, 1]),
        "sigma": bearing_sigma * ca.sqrt(largest),
        "radius": bearing_sigma * ca.sqrt(a + d),
        "sensor_gdop2": sensor[0, 0] + sensor[1, 1],
    }
