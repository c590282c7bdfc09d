"""Room-sized motions (the paper's walking, running, head-moving and flight sequences).

Every motion is a :class:`Trajectory` of sinusoids that stays inside a room
``x in [-Lx/2, Lx/2], y in [-Ly/2, Ly/2], z in [0, Lz]`` (the room of
:func:`visfm_gtsam.sim.render.make_room_scene`):

1. The horizontal path is an orbit around the room's centre: an ellipse with
   semi-axes ``Lx/2 - margin - wobble`` and ``Ly/2 - margin - wobble`` travelled
   at the requested speed, plus small random wobbles; so the body stays
   ``>= margin`` m from every wall and ``>= inner`` m from the centre (where the
   scene's pillar stands).
2. Height: a base height plus the motion's vertical bounce (step frequency for
   walking and running) or a slow 3-D oscillation (flight).
3. Yaw: the orbit's heading ``w t + phase`` (a linear term), turned outwards by
   ``look_out`` rad so the forward-looking cameras see the walls obliquely, plus
   head motion; pitch and roll: small oscillations (large and fast for "head").

Body axes: x forward, z up (the rigs of :mod:`.scene` and :mod:`.rendered` look
along body x).  The orbit direction and all phases come from the rng.
"""

from __future__ import annotations

import numpy as np

from .._checks import describe, finite_scalar, float_array
from ..errors import InputError
from .trajectory import Sinusoids, Trajectory

__all__ = ["MOTIONS", "make_motion", "room_walking", "room_running", "room_head_moving", "room_flight",
           "max_wall_clearance_violation"]

MOTIONS = ("walking", "running", "head", "flight")


def _phases(rng, n):
    return tuple(float(x) for x in rng.uniform(0, 2 * np.pi, n))


def _orbit(rng, room_size, margin: float, speed: float, wobble: float, inner: float):
    """x, y Sinusoids of an elliptic orbit and its angular rate w (signed) and phase."""
    size = float_array("room_size", room_size, (3,))
    margin = finite_scalar("margin", margin, positive=True)
    speed = finite_scalar("speed", speed, positive=True)
    a = size[0] / 2 - margin - wobble
    b = size[1] / 2 - margin - wobble
    if min(a, b) - wobble < inner:
        raise InputError("room_size", f"a room leaving an orbit >= {inner:g} m from the centre with margin "
                         f"{margin:g} m (extents >= {2 * (inner + margin + 2 * wobble):.2f} m)", f"{size.tolist()}")
    w = speed / np.sqrt(0.5 * (a * a + b * b)) * (1 if rng.random() < 0.5 else -1)
    ph = float(rng.uniform(0, 2 * np.pi))
    fw = rng.uniform(0.15, 0.35, 2)
    x = Sinusoids(0.0, 0.0, (a, 0.5 * wobble, 0.5 * wobble), (w, 2 * np.pi * fw[0], 2 * np.pi * fw[1]),
                  (ph + np.pi / 2,) + _phases(rng, 2))
    y = Sinusoids(0.0, 0.0, (b, 0.5 * wobble, 0.5 * wobble), (w, 2 * np.pi * fw[1], 2 * np.pi * fw[0] * 1.3),
                  (ph,) + _phases(rng, 2))
    return size, x, y, w, ph


def _yaw(w: float, ph: float, look_out: float, amps, freqs_hz, rng) -> Sinusoids:
    """Heading of the orbit x = a cos(wt + ph), y = b sin(wt + ph) (about wt + ph +- pi/2, exact for
    a circle), turned outwards by look_out rad, plus oscillations."""
    heading0 = ph + np.pi / 2 if w > 0 else ph - np.pi / 2
    out = -look_out if w > 0 else look_out
    return Sinusoids(heading0 + out, w, tuple(float(a) for a in amps),
                     tuple(2 * np.pi * float(f) for f in freqs_hz), _phases(rng, len(amps)))


def _osc(rng, c: float, amps, freqs_hz) -> Sinusoids:
    return Sinusoids(float(c), 0.0, tuple(float(a) for a in amps), tuple(2 * np.pi * float(f) for f in freqs_hz),
                     _phases(rng, len(amps)))


def _check_rng(rng):
    if not isinstance(rng, np.random.Generator):
        raise InputError("rng", "a numpy Generator", describe(rng))


def room_walking(rng: np.random.Generator, room_size=(8.0, 6.0, 3.0), *, speed: float = 1.2,
                 margin: float = 1.5, gravity: float = 9.81) -> Trajectory:
    """Walking around the room at ~``speed`` m/s: 1.6-2.0 Hz vertical bob (~2.5 cm), half-step sway,
    gentle head motion (peak ~70 deg/s), eye height 1.5-1.7 m."""
    _check_rng(rng)
    size, x, y, w, ph = _orbit(rng, room_size, margin, speed, 0.15, 0.9)
    f = rng.uniform(1.6, 2.0)
    z = _osc(rng, min(rng.uniform(1.5, 1.7), size[2] - 0.5), [0.025, 0.04, 0.008], [f, 0.2, 2 * f])
    yaw = _yaw(w, ph, rng.uniform(0.2, 0.5), [0.25, 0.08, 0.02], [0.15, 0.43, f / 2], rng)
    pitch = _osc(rng, rng.uniform(-0.05, 0.1), [0.1, 0.04, 0.01], [0.21, 0.53, f])
    roll = _osc(rng, 0.0, [0.05, 0.03, 0.012], [0.17, 0.61, f / 2])
    return Trajectory((x, y, z), (yaw, pitch, roll), gravity)


def room_running(rng: np.random.Generator, room_size=(8.0, 6.0, 3.0), *, speed: float = 2.5,
                 margin: float = 1.5, gravity: float = 9.81) -> Trajectory:
    """Running around the room at ~``speed`` m/s: 2.5-3.0 Hz vertical bounce (~4 cm, ~12 m/s^2 peak),
    sway and pitch/roll at the step frequency (peak ~120 deg/s)."""
    _check_rng(rng)
    size, x, y, w, ph = _orbit(rng, room_size, margin, speed, 0.15, 0.9)
    f = rng.uniform(2.5, 3.0)
    z = _osc(rng, min(rng.uniform(1.4, 1.6), size[2] - 0.5), [0.04, 0.05, 0.01], [f, 0.25, 2 * f])
    yaw = _yaw(w, ph, rng.uniform(0.2, 0.5), [0.2, 0.05, 0.04], [0.2, 0.5, f / 2], rng)
    pitch = _osc(rng, rng.uniform(-0.05, 0.1), [0.08, 0.03, 0.03], [0.23, 0.6, f])
    roll = _osc(rng, 0.0, [0.05, 0.04, 0.03], [0.19, 0.7, f / 2])
    return Trajectory((x, y, z), (yaw, pitch, roll), gravity)


def room_head_moving(rng: np.random.Generator, room_size=(8.0, 6.0, 3.0), *, speed: float = 0.6,
                     margin: float = 1.5, gravity: float = 9.81) -> Trajectory:
    """Slow walk with fast head rotations: yaw +-0.6 rad at 0.6-0.9 Hz (~150-200 deg/s peak),
    pitch +-0.3 rad and roll +-0.15 rad at ~1 Hz."""
    _check_rng(rng)
    size, x, y, w, ph = _orbit(rng, room_size, margin, speed, 0.1, 0.9)
    f = rng.uniform(1.5, 1.8)
    fy, fp, fr = rng.uniform(0.6, 0.9), rng.uniform(0.8, 1.2), rng.uniform(0.9, 1.3)
    z = _osc(rng, min(rng.uniform(1.5, 1.7), size[2] - 0.5), [0.015, 0.03], [f, 0.2])
    yaw = _yaw(w, ph, rng.uniform(0.2, 0.5), [0.6, 0.15], [fy, 0.21], rng)
    pitch = _osc(rng, rng.uniform(-0.05, 0.1), [0.3, 0.05], [fp, 0.3])
    roll = _osc(rng, 0.0, [0.15, 0.04], [fr, 0.4])
    return Trajectory((x, y, z), (yaw, pitch, roll), gravity)


def room_flight(rng: np.random.Generator, room_size=(8.0, 6.0, 3.0), *, speed: float = 1.0,
                margin: float = 1.5, gravity: float = 9.81) -> Trajectory:
    """A MAV flying around the room at ~``speed`` m/s: smooth 3-D path (height 1-2 m, +-0.4 m at
    0.1-0.2 Hz), yaw turning with the orbit plus +-0.5 rad, roll/pitch up to ~6 deg."""
    _check_rng(rng)
    size, x, y, w, ph = _orbit(rng, room_size, margin, speed, 0.15, 0.9)
    hz = min(1.5, size[2] / 2)
    amp_z = min(0.4, hz - 0.5, size[2] - hz - 0.5)
    z = _osc(rng, hz, [amp_z * 0.7, amp_z * 0.3], rng.uniform(0.08, 0.2, 2))
    yaw = _yaw(w, ph, rng.uniform(0.0, 0.5), [0.5, 0.1], rng.uniform(0.05, 0.2, 2), rng)
    pitch = _osc(rng, 0.0, [0.06, 0.03], rng.uniform(0.1, 0.4, 2))
    roll = _osc(rng, 0.0, [0.06, 0.03], rng.uniform(0.1, 0.4, 2))
    return Trajectory((x, y, z), (yaw, pitch, roll), gravity)


_BUILDERS = {"walking": room_walking, "running": room_running, "head": room_head_moving, "flight": room_flight}


def make_motion(name: str, rng: np.random.Generator, room_size=(8.0, 6.0, 3.0), **kwargs) -> Trajectory:
    """One of :data:`MOTIONS` by name ("walking", "running", "head", "flight")."""
    if name not in _BUILDERS:
        raise InputError("motion", f"one of {MOTIONS}", describe(name))
    return _BUILDERS[name](rng, room_size, **kwargs)


def max_wall_clearance_violation(traj: Trajectory, room_size, margin: float, duration: float,
                                 step: float = 0.01) -> float:
    """Largest amount (m) by which the body comes closer than ``margin`` to a wall (or than
    ``min(margin, 0.5)`` to the floor or ceiling) over [0, duration] s, sampled every ``step`` s;
    0 when it never does."""
    size = float_array("room_size", room_size, (3,))
    t = np.arange(0.0, finite_scalar("duration", duration, positive=True) + step, step)
    p = traj.position(t)
    lo = np.array([-size[0] / 2, -size[1] / 2, 0.0]) + margin
    hi = np.array([size[0] / 2, size[1] / 2, size[2]]) - margin
    hi[2] = size[2] - min(margin, 0.5)
    lo[2] = min(margin, 0.5)
    return float(max(0.0, np.max(lo - p), np.max(p - hi)))
