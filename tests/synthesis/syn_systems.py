"""Random LTI systems frozen by seed, and the Crazyflie rotor-failure plant."""

import control
import numpy as np


def stable_ss(seed, n=4, m=1, p=1, dt=0.0, with_d=False, unstable=0):
    """A random minimal-looking system with ``unstable`` RHP (or outside-unit-circle) modes."""
    rng = np.random.default_rng(seed)
    blocks = []
    k = 0
    while k < n:
        if n - k >= 2 and rng.random() < 0.5:
            a, b = -rng.uniform(0.1, 5.0), rng.uniform(0.2, 10.0)
            blocks.append(np.array([[a, b], [-b, a]]))
            k += 2
        else:
            blocks.append(np.array([[-rng.uniform(0.1, 5.0)]]))
            k += 1
    import scipy.linalg as sla

    J = sla.block_diag(*blocks)
    for i in range(unstable):
        J[i, i] = abs(J[i, i]) + 0.5  # flip sign of a real part
    T = rng.standard_normal((n, n)) + 3 * np.eye(n)
    A = T @ J @ np.linalg.inv(T)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) * 0.5 if with_d else np.zeros((p, m))
    G = control.ss(A, B, C, D)
    if dt:
        Ad = sla.expm(A * dt)
        # exact ZOH
        M = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
        G = control.ss(Ad, M[:n, n:], C, D, dt)
    return G


def rotor_plant(sigma=1):
    """Crazyflie rotor-failure plant (docs/studies/crazyflie_wind_and_rotor_failure.md, rotor-failure
    model; k_r = 1.0973e-5, r̄ = 90.956 rad/s), inputs scaled by mg, mgL, mgd."""
    m, g, Ixx, Iyy, Izz, L, d, kr = (
        0.030,
        9.81,
        1.43e-5,
        1.43e-5,
        2.89e-5,
        0.046,
        3.3913e-3,
        1.0973e-5,
    )
    rb = m * g * d / kr
    A = np.array(
        [
            [0, rb, 1, 0, 0],
            [-rb, 0, 0, 1, 0],
            [0, 0, -kr / Ixx, (Iyy - Izz) * rb / Ixx, 0],
            [0, 0, (Izz - Ixx) * rb / Iyy, -kr / Iyy, 0],
            [0, 0, 0, 0, -kr / Izz],
        ]
    )
    B = np.array(
        [
            [0, 0, 0],
            [0, 0, 0],
            [sigma * L / (2 * Ixx), 0, -sigma * L / (2 * d * Ixx)],
            [0, 1 / Iyy, 0],
            [0, 0, 1 / Izz],
        ]
    )
    C = np.array([[1.0, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 0, 0, 1]])
    Su = np.diag([m * g, m * g * L, m * g * d])
    return control.ss(A, B @ Su, C, np.zeros((3, 3)))


def grid_hinf(G, w):
    """max σ̄ over a grid (a lower bound of the H∞ norm), python-control's frequency response."""
    resp = control.frequency_response(G, w)
    H = np.asarray(resp.complex).reshape(G.noutputs, G.ninputs, len(w))
    return max(np.linalg.svd(H[:, :, k], compute_uv=False)[0] for k in range(len(w)))


def closed_loop_poles(G, K):
    """Poles of python-control's negative-feedback loop feedback(G*K) (independent route)."""
    return control.feedback(control.ss(G) * control.ss(K), np.eye(G.noutputs)).poles()
