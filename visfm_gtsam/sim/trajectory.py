"""Smooth continuous-time trajectories with analytic derivatives.

Position and Z-Y-X Euler angles (yaw, pitch, roll) of the IMU/body frame in a
z-up world are each ``c + v t + sum_i a_i sin(w_i t + phi_i)``, so velocity,
acceleration, angular velocity and specific force are exact at any time: the
IMU is sampled from the continuous motion, not from a discrete model.

``R_wb = Rz(yaw) Ry(pitch) Rx(roll)``; body angular velocity from the Euler rates
``w_b = [r' - y' sin p, p' cos r + y' sin r cos p, -p' sin r + y' cos r cos p]``.
Specific force ``f = R_wb^T (a_w - g_w)`` with ``g_w = [0, 0, -gravity]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["Sinusoids", "Trajectory", "walking_trajectory", "constant_velocity_trajectory",
           "static_trajectory", "pure_rotation_trajectory", "planar_translation_trajectory"]


@dataclass(frozen=True)
class Sinusoids:
    """``c + v t + sum_i a_i sin(w_i t + phi_i)`` and its first two derivatives."""

    c: float = 0.0
    v: float = 0.0
    a: tuple = ()
    w: tuple = ()
    phi: tuple = ()

    def __post_init__(self):
        if not (len(self.a) == len(self.w) == len(self.phi)):
            raise InputError("Sinusoids", "a, w and phi of equal length",
                             f"{len(self.a)}, {len(self.w)}, {len(self.phi)}")

    def eval(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        a = np.asarray(self.a, dtype=float)
        w = np.asarray(self.w, dtype=float)
        ph = np.asarray(self.phi, dtype=float)
        arg = t[..., None] * w + ph
        if order == 0:
            return self.c + self.v * t + (a * np.sin(arg)).sum(-1)
        if order == 1:
            return self.v + (a * w * np.cos(arg)).sum(-1)
        if order == 2:
            return -(a * w * w * np.sin(arg)).sum(-1)
        raise InputError("order", "0, 1 or 2", repr(order))


def _rot_zyx(yaw, pitch, roll) -> np.ndarray:
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    R = np.empty(np.shape(yaw) + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


@dataclass(frozen=True)
class Trajectory:
    """Body (IMU) trajectory in a z-up world; optional fixed world transform.

    pos: three :class:`Sinusoids` (x, y, z), m.  euler: (yaw, pitch, roll), rad.
    world_R, world_p: the simulated world is re-expressed as
    ``x' = world_R x + world_p`` (gravity rotates with it) -- the IMU readings do
    not change, which invariance tests use.
    """

    pos: tuple
    euler: tuple
    gravity: float = 9.81
    world_R: np.ndarray = field(default_factory=lambda: np.eye(3))
    world_p: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def g_world(self) -> np.ndarray:
        return self.world_R @ np.array([0.0, 0.0, -self.gravity])

    def _euler(self, t, order):
        return [s.eval(t, order) for s in self.euler]

    def rotation(self, t) -> np.ndarray:
        """R_wb (n, 3, 3)."""
        y, p, r = self._euler(np.atleast_1d(t), 0)
        return self.world_R @ _rot_zyx(y, p, r)

    def position(self, t) -> np.ndarray:
        t = np.atleast_1d(t)
        p = np.stack([s.eval(t, 0) for s in self.pos], axis=-1)
        return p @ self.world_R.T + self.world_p

    def velocity(self, t) -> np.ndarray:
        t = np.atleast_1d(t)
        return np.stack([s.eval(t, 1) for s in self.pos], axis=-1) @ self.world_R.T

    def acceleration(self, t) -> np.ndarray:
        t = np.atleast_1d(t)
        return np.stack([s.eval(t, 2) for s in self.pos], axis=-1) @ self.world_R.T

    def omega_body(self, t) -> np.ndarray:
        """Angular velocity of the body in the body frame, rad/s (n, 3)."""
        t = np.atleast_1d(t)
        _, p, r = self._euler(t, 0)
        yd, pd, rd = self._euler(t, 1)
        return np.stack([rd - yd * np.sin(p),
                         pd * np.cos(r) + yd * np.sin(r) * np.cos(p),
                         -pd * np.sin(r) + yd * np.cos(r) * np.cos(p)], axis=-1)

    def specific_force(self, t) -> np.ndarray:
        """f = R_wb^T (a_w - g_w) in the body frame, m/s^2 (n, 3)."""
        R = self.rotation(t)
        return np.einsum("nji,nj->ni", R, self.acceleration(t) - self.g_world)

    def transformed(self, world_R, world_p) -> "Trajectory":
        """The same motion expressed in another world frame (``x' = world_R x + world_p``)."""
        Rw = np.asarray(world_R, dtype=float)
        return Trajectory(self.pos, self.euler, self.gravity, Rw @ self.world_R, Rw @ self.world_p + world_p)


def _rand_sin(rng, amps, freqs_hz) -> tuple:
    a = tuple(float(x) for x in amps)
    w = tuple(2 * np.pi * float(f) for f in freqs_hz)
    ph = tuple(float(x) for x in rng.uniform(0, 2 * np.pi, len(a)))
    return a, w, ph


def walking_trajectory(rng: np.random.Generator, speed: float = 1.0, gravity: float = 9.81) -> Trajectory:
    """Walking with head motion: ~``speed`` m/s forward along a gently curving path,
    1.8 Hz vertical bob (~3 m/s^2 peak), 0.9 Hz sway, looking around in yaw,
    pitch and roll (rotation about all axes, up to ~60 deg/s)."""
    f_step = rng.uniform(1.6, 2.0)
    x = Sinusoids(0.0, speed, *_rand_sin(rng, [0.02, 0.5], [f_step, 0.05]))
    y = Sinusoids(0.0, 0.0, *_rand_sin(rng, [0.03, 1.2, 0.3], [f_step / 2, 0.04, 0.11]))
    z = Sinusoids(1.6, 0.0, *_rand_sin(rng, [0.025, 0.05, 0.01], [f_step, 0.3, 2 * f_step]))
    yaw = Sinusoids(0.0, 0.0, *_rand_sin(rng, [0.35, 0.15, 0.03], [0.13, 0.41, f_step / 2]))
    pitch = Sinusoids(0.05, 0.0, *_rand_sin(rng, [0.15, 0.06, 0.01], [0.23, 0.57, f_step]))
    roll = Sinusoids(0.0, 0.0, *_rand_sin(rng, [0.08, 0.04, 0.015], [0.19, 0.71, f_step / 2]))
    return Trajectory((x, y, z), (yaw, pitch, roll), gravity)


def constant_velocity_trajectory(velocity=(1.0, 0.0, 0.0), gravity: float = 9.81) -> Trajectory:
    """Straight line at constant velocity, constant orientation (degenerate for a single camera)."""
    vx, vy, vz = (float(v) for v in velocity)
    return Trajectory((Sinusoids(0.0, vx), Sinusoids(0.0, vy), Sinusoids(1.6, vz)),
                      (Sinusoids(0.0), Sinusoids(0.05), Sinusoids(0.0)), gravity)


def static_trajectory(gravity: float = 9.81, tilt: float = 0.1) -> Trajectory:
    """At rest, slightly tilted."""
    return Trajectory((Sinusoids(0.0), Sinusoids(0.0), Sinusoids(1.6)),
                      (Sinusoids(0.3), Sinusoids(tilt), Sinusoids(-0.5 * tilt)), gravity)


def pure_rotation_trajectory(rng: np.random.Generator, gravity: float = 9.81) -> Trajectory:
    """Rotation about all axes about a fixed point (the IMU origin): no translation."""
    return Trajectory((Sinusoids(0.0), Sinusoids(0.0), Sinusoids(1.6)),
                      (Sinusoids(0.0, 0.0, *_rand_sin(rng, [0.3], [0.4])),
                       Sinusoids(0.05, 0.0, *_rand_sin(rng, [0.15], [0.5])),
                       Sinusoids(0.0, 0.0, *_rand_sin(rng, [0.1], [0.6]))), gravity)


def planar_translation_trajectory(rng: np.random.Generator, gravity: float = 9.81) -> Trajectory:
    """Varying acceleration in the horizontal plane, orientation constant (b_a unobservable)."""
    return Trajectory((Sinusoids(0.0, 0.8, *_rand_sin(rng, [0.1], [0.9])),
                       Sinusoids(0.0, 0.0, *_rand_sin(rng, [0.15], [0.7])),
                       Sinusoids(1.6)),
                      (Sinusoids(0.0), Sinusoids(0.05), Sinusoids(0.0)), gravity)
