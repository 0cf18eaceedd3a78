"""A small stand-in plant for the engine tests: a "+" quadrotor written
independently of workbench.dynamics in plain numpy (batched RK4), with the
state layout and model protocol of docs/interfaces.md."""

from __future__ import annotations

import numpy as np


class StandinEnv:
    def __init__(self, n, nr, instant_motors, saturate):
        self.wind_force = np.zeros((n, 3))
        self.wind_velocity = np.zeros((n, 3))
        self.ext_torque = np.zeros((n, 3))
        self.rotor_effectiveness = np.ones((n, nr))
        self.inertia_scale = np.ones(n)
        self.instant_motors = instant_motors
        self.saturate = saturate


class StandinQuad:
    """Crazyflie-sized "+" quadrotor: rotor i at arm L along +x, +y, −x, −y,
    spins s = (+1, −1, +1, −1); first-order motors; no drag."""

    def __init__(
        self,
        mass=0.030,
        J=(1.43e-5, 1.43e-5, 2.89e-5),
        L=0.046,
        kf=2.3e-8,
        km=7.8e-11,
        g=9.81,
        tau=0.005,
        omega_max=2500.0,
    ):
        self.mass, self.J, self.L, self.kf, self.km, self.g = mass, np.array(J), L, kf, km, g
        self.tau, self.omega_max = tau, omega_max
        self.nx, self.nu, self.n_rotors, self.n_flaps = 17, 4, 4, 0
        self.pos = np.array([[L, 0, 0], [0, L, 0], [-L, 0, 0], [0, -L, 0.0]])
        self.spin = np.array([1.0, -1.0, 1.0, -1.0])
        self.u_min = np.zeros(4)
        self.u_max = np.full(4, omega_max)
        self.step_calls = 0

    def env(self, n, instant_motors=False, saturate=True):
        return StandinEnv(n, 4, instant_motors, saturate)

    @property
    def omega_hover(self):
        return np.sqrt(self.mass * self.g / (4 * self.kf))

    def hover_state(self, n):
        x = np.zeros((n, self.nx))
        x[:, 6] = 1.0
        x[:, 13:] = self.omega_hover
        return x

    def hover_input(self, n):
        return np.full((n, 4), self.omega_hover)

    def rhs(self, t, x, u, env):
        w = x[:, 13:17]
        c = np.clip(u, 0, self.omega_max) if env.saturate else u
        if env.instant_motors:
            w = c
            wdot = np.zeros_like(w)
        else:
            wdot = (c - w) / self.tau
        f = self.kf * w * w * env.rotor_effectiveness
        T = f.sum(axis=1)
        tau_b = (
            np.stack(
                [
                    (self.pos[:, 1] * f).sum(1),
                    -(self.pos[:, 0] * f).sum(1),
                    (self.spin * self.km * w * w * env.rotor_effectiveness).sum(1),
                ],
                axis=1,
            )
            + env.ext_torque
        )
        qw, qx, qy, qz = x[:, 6], x[:, 7], x[:, 8], x[:, 9]
        zb = np.stack(
            [2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)], 1
        )
        acc = zb * (T / self.mass)[:, None] + env.wind_force / self.mass
        acc[:, 2] -= self.g
        p, q, r = x[:, 10], x[:, 11], x[:, 12]
        qdot = 0.5 * np.stack(
            [
                -qx * p - qy * q - qz * r,
                qw * p + qy * r - qz * q,
                qw * q + qz * p - qx * r,
                qw * r + qx * q - qy * p,
            ],
            1,
        )
        om = x[:, 10:13]
        J = self.J * env.inertia_scale[:, None]
        wdot_b = (tau_b - np.cross(om, J * om)) / J
        return np.concatenate([x[:, 3:6], acc, qdot, wdot_b, wdot], axis=1)

    def step(self, x, u, dt, env, nsteps=1):
        self.step_calls += 1
        x = x.copy()
        for _ in range(nsteps):
            if env.instant_motors:
                x[:, 13:17] = np.clip(u, 0, self.omega_max) if env.saturate else u
            k1 = self.rhs(0, x, u, env)
            k2 = self.rhs(0, x + 0.5 * dt * k1, u, env)
            k3 = self.rhs(0, x + 0.5 * dt * k2, u, env)
            k4 = self.rhs(0, x + dt * k3, u, env)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x
