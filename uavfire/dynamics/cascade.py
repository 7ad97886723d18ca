"""The quadrotor's cascaded controller (and the geofence on its setpoints) for many drones in
one compiled call per physics step, and the braking rule that the geofence, the baselines and
APE2's reward predictor plan stops with (:func:`stopping_speed`, :func:`stopping_distance`).

``control_step`` is the per-drone scalar cascade, looped over rows of drones; numba compiles
it (:func:`kernel`), so that one call writes the commands of every drone of a scene, with no
numpy call and no Python float in between.  The state arrays carry a leading scene axis
(``qpos`` (K, nq), ``xfrc`` (K, nbody, 6), …) and each drone row names its scene, so the same
call can serve the drones of K simulators whose states are stacked; a single scene passes its
``MjData`` arrays as (1, …) views.

``QuadrotorDynamics(backend="python")``, and every quadrotor where numba is not installed,
runs ``control_step`` itself, uncompiled: the reference the tests compare the kernel against.
"""

from __future__ import annotations

import functools
import importlib.util
import math

import numpy as np

NUMBA = importlib.util.find_spec("numba") is not None
"""Whether numba is installed (a declared dependency); without it the plug-in runs
``control_step`` uncompiled.  numba itself is imported on first use, so ``import uavfire``
stays light."""

# Columns of ``index`` (int64, one row per drone).
I_SCENE, I_QPOS, I_QVEL, I_BODY, I_ACT = 0, 1, 2, 3, 4
INDEX_COLUMNS = I_ACT + 4
# Columns of ``const`` (float64, one row per drone).
C_MASS, C_CAP, C_INERTIA, C_MIXER, C_LOW, C_HIGH, C_ROTOR_POS, C_ROTOR_WRENCH = 0, 1, 2, 11, 27, 31, 35, 47
CONST_COLUMNS = C_ROTOR_WRENCH + 24
# Entries of ``gains`` (float64, shared by all drones); wind and braking are 3-vectors.
G_GRAVITY, G_KV, G_TILT, G_AZ, G_KATT, G_RATE_CLIP, G_KRATE, G_DRAG, G_KI, G_INTEGRAL = range(10)
G_DT, G_LAG_ALPHA, G_WIND, G_GUST_DECAY, G_GUST_DRIVE, G_ROTOR_RADIUS = 10, 11, 12, 15, 16, 17
G_FENCE_GAIN, G_FENCE_LAG, G_BRAKING = 18, 19, 20
# The fence's guard (``DroneDynamics`` GUARD_*): reaction lag, the deceleration it plans with
# per axis, the floor band with the tilt (its tangent) allowed at its bottom, and the
# collective's floor (share of the weight) for the roll-and-pitch-first mixer.
G_GUARD_LAG, G_GUARD_ACCEL, G_FLOOR_BAND, G_FLOOR_TAN, G_MIN_COLLECTIVE = 23, 24, 27, 28, 29
# The steady wind the autopilot knows (with ``KNOWN_WIND``): its drag is fed forward.
G_KNOWN_WIND = 30
GAIN_COUNT = G_KNOWN_WIND + 3
# Columns of ``state`` (float64, one row per drone): the controller's memory.
S_INTEGRAL, S_ROTOR, S_GUST = 0, 1, 5
STATE_COLUMNS = S_GUST + 3
# Bits of ``flags``.
LAG, WIND, GUST, GROUND, FENCE, KNOWN_WIND = 1, 2, 4, 8, 16, 32


def control_step(
    qpos, qvel, ctrl, xfrc, setpoints, index, const, gains, state, noise, noise_row, fence, flags
):
    """One physics step of commands for every drone row.

    ``qpos`` (K, nq), ``qvel`` (K, nv), ``ctrl`` (K, nu), ``xfrc`` (K, nbody, 6): the scenes'
    MuJoCo arrays, written in place (ctrl, xfrc).  ``setpoints`` (M, 3) m/s world frame;
    ``index`` (M, 8), ``const`` (M, 71), ``gains`` (GAIN_COUNT,), ``state`` (M, 8, updated): layouts
    above.  ``noise`` (B, 3M) and ``noise_row``: this step's gust noise (with ``GUST``).
    ``fence`` (2, 3): low and high corners the drones' centres must stop inside (with ``FENCE``).
    """
    g = gains[G_GRAVITY]
    kv = gains[G_KV]
    tilt_limit = gains[G_TILT]
    az_limit = gains[G_AZ]
    k_att = gains[G_KATT]
    rate_clip = gains[G_RATE_CLIP]
    k_rate = gains[G_KRATE]
    drag_c = gains[G_DRAG]
    ki = gains[G_KI]
    integral_limit = gains[G_INTEGRAL]
    dt = gains[G_DT]
    alpha = gains[G_LAG_ALPHA]
    lag_on = (flags & LAG) != 0
    wind_on = (flags & WIND) != 0
    gust_on = (flags & GUST) != 0
    ground_on = (flags & GROUND) != 0
    fence_on = (flags & FENCE) != 0
    known_on = (flags & KNOWN_WIND) != 0
    for i in range(index.shape[0]):
        k = index[i, I_SCENE]
        a = index[i, I_QPOS]
        b = index[i, I_QVEL]
        body = index[i, I_BODY]
        if gust_on:
            # Gauss–Markov gusts: g ← a·g + σ·√(1 − a²)·n.
            for axis in range(3):
                state[i, S_GUST + axis] = (
                    gains[G_GUST_DECAY] * state[i, S_GUST + axis]
                    + gains[G_GUST_DRIVE] * noise[noise_row, 3 * i + axis]
                )
        qw, qx, qy, qz = qpos[k, a + 3], qpos[k, a + 4], qpos[k, a + 5], qpos[k, a + 6]
        vx, vy, vz = qvel[k, b], qvel[k, b + 1], qvel[k, b + 2]
        wx, wy, wz = qvel[k, b + 3], qvel[k, b + 4], qvel[k, b + 5]
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * n, qx * n, qy * n, qz * n
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)

        dx, dy, dz = -drag_c * vx, -drag_c * vy, -drag_c * vz
        if wind_on:
            ux, uy, uz = gains[G_WIND], gains[G_WIND + 1], gains[G_WIND + 2]
            if gust_on:
                ux, uy, uz = ux + state[i, S_GUST], uy + state[i, S_GUST + 1], uz + state[i, S_GUST + 2]
            xfrc[k, body, 0] = dx + drag_c * ux
            xfrc[k, body, 1] = dy + drag_c * uy
            xfrc[k, body, 2] = dz + drag_c * uz
        else:
            xfrc[k, body, 0] = dx
            xfrc[k, body, 1] = dy
            xfrc[k, body, 2] = dz
        if known_on:
            # The known steady wind's drag joins the still-air drag the thrust cancels.
            dx = dx + drag_c * gains[G_KNOWN_WIND]
            dy = dy + drag_c * gains[G_KNOWN_WIND + 1]
            dz = dz + drag_c * gains[G_KNOWN_WIND + 2]

        sx, sy, sz = setpoints[i, 0], setpoints[i, 1], setpoints[i, 2]
        bx = by = bz = 0.0
        height = band = gains[G_FLOOR_BAND]
        tilt_cap = tilt_limit
        if fence_on:
            # DroneDynamics.fence: toward a face, the speed the drone can still brake from
            # (d = v·τ + v²/2a) and, close in, a position loop of half the velocity gain.
            lag = gains[G_FENCE_LAG]
            gain = gains[G_FENCE_GAIN]
            px, py, pz = qpos[k, a], qpos[k, a + 1], qpos[k, a + 2]
            sx = _fenced(sx, px, fence[0, 0], fence[1, 0], gains[G_BRAKING], lag, gain)
            sy = _fenced(sy, py, fence[0, 1], fence[1, 1], gains[G_BRAKING + 1], lag, gain)
            sz = _fenced(sz, pz, fence[0, 2], fence[1, 2], gains[G_BRAKING + 2], lag, gain)
            # The guard (DroneDynamics.GUARD_LAG): brake harder where the measured velocity
            # would carry the drone past the fence line.
            lag = gains[G_GUARD_LAG]
            bx = _guard(px, vx, fence[0, 0], fence[1, 0], gains[G_GUARD_ACCEL], tilt_limit, lag)
            by = _guard(py, vy, fence[0, 1], fence[1, 1], gains[G_GUARD_ACCEL + 1], tilt_limit, lag)
            bz = _guard(pz, vz, fence[0, 2], fence[1, 2], gains[G_GUARD_ACCEL + 2], az_limit, lag)
            height = pz - fence[0, 2]
        integral = state[i, S_INTEGRAL] + ki * (sz - vz) * dt
        integral = min(max(integral, -integral_limit), integral_limit)
        if bz != 0.0 and bz * integral < 0.0:
            integral = 0.0  # anti-windup: the integral never pushes toward the face braked from
        state[i, S_INTEGRAL] = integral
        ax, ay, az = kv * (sx - vx), kv * (sy - vy), kv * (sz - vz) + integral
        if bz > 0.0:
            az = max(az, bz)
        elif bz < 0.0:
            az = min(az, bz)
        az = min(max(az, -az_limit), az_limit)
        if height < band:
            # Near the floor the desired tilt narrows toward the floor's bound, whatever az
            # is: a swinging attitude costs lift, and there is no height left to lose.
            tan_tilt = gains[G_FLOOR_TAN] + (tilt_limit / g - gains[G_FLOOR_TAN]) * max(height, 0.0) / band
            tilt_cap = min(tilt_limit, tan_tilt * (g + az))
        ax, ay = _tilt_limited(ax, ay, bx, by, tilt_cap)
        m = const[i, C_MASS]
        fx, fy, fz = m * ax - dx, m * ay - dy, m * (az + g) - dz
        cap = const[i, C_CAP]
        if fx * fx + fy * fy + fz * fz > cap * cap:
            if fz >= cap:
                fx, fy, fz = 0.0, 0.0, cap
            else:
                shrink = math.sqrt(cap * cap - fz * fz) / math.hypot(fx, fy)
                fx, fy = fx * shrink, fy * shrink

        thrust = fx * r02 + fy * r12 + fz * r22
        n = 1.0 / math.sqrt(fx * fx + fy * fy + fz * fz)
        zx, zy, zz = fx * n, fy * n, fz * n
        n = 1.0 / math.sqrt(zz * zz + zy * zy)
        yy, yz = zz * n, -zy * n
        xx, xy, xz = yy * zz - yz * zy, yz * zx, -yy * zx

        m01 = xx * r01 + xy * r11 + xz * r21
        m02 = xx * r02 + xy * r12 + xz * r22
        m10 = yy * r10 + yz * r20
        m12 = yy * r12 + yz * r22
        m20 = zx * r00 + zy * r10 + zz * r20
        m21 = zx * r01 + zy * r11 + zz * r21
        px = min(max(k_att * (m21 - m12), -rate_clip), rate_clip)
        py = min(max(k_att * (m02 - m20), -rate_clip), rate_clip)
        pz = min(max(k_att * (m10 - m01), -rate_clip), rate_clip)

        j = C_INERTIA
        j00, j01, j02 = const[i, j], const[i, j + 1], const[i, j + 2]
        j10, j11, j12 = const[i, j + 3], const[i, j + 4], const[i, j + 5]
        j20, j21, j22 = const[i, j + 6], const[i, j + 7], const[i, j + 8]
        ex, ey, ez = k_rate * (px - wx), k_rate * (py - wy), k_rate * (pz - wz)
        hx = j00 * wx + j01 * wy + j02 * wz
        hy = j10 * wx + j11 * wy + j12 * wz
        hz = j20 * wx + j21 * wy + j22 * wz
        tx = j00 * ex + j01 * ey + j02 * ez + wy * hz - wz * hy
        ty = j10 * ex + j11 * ey + j12 * ez + wz * hx - wx * hz
        tz = j20 * ex + j21 * ey + j22 * ez + wx * hy - wy * hx

        if fence_on:
            # Under the fence the collective rises, up to MIN_COLLECTIVE of the weight, until every
            # rotor can give its share of the roll and pitch torque: at a near-zero collective
            # the desaturating mixer has no torque left, and a swinging drone tumbles.
            floor_thrust = 0.0
            for r in range(4):
                row = C_MIXER + 4 * r
                torque = const[i, row + 1] * tx + const[i, row + 2] * ty
                floor_thrust = max(floor_thrust, (const[i, C_LOW + r] - torque) / const[i, row])
            thrust = max(thrust, min(floor_thrust, gains[G_MIN_COLLECTIVE] * m * g))

        # Mixer, collective first: the torque part is scaled down where a rotor would leave
        # its range (the scale is shared, so the commands are written in a second pass).
        scale = 1.0
        base0 = base1 = base2 = base3 = 0.0
        torque0 = torque1 = torque2 = torque3 = 0.0
        for r in range(4):
            row = C_MIXER + 4 * r
            lo = const[i, C_LOW + r]
            hi = const[i, C_HIGH + r]
            base = min(max(const[i, row] * thrust, lo), hi)
            torque = const[i, row + 1] * tx + const[i, row + 2] * ty
            if not fence_on:
                torque += const[i, row + 3] * tz
            if base + scale * torque > hi:
                scale = (hi - base) / torque
            elif base + scale * torque < lo:
                scale = (lo - base) / torque
            if r == 0:
                base0, torque0 = base, torque
            elif r == 1:
                base1, torque1 = base, torque
            elif r == 2:
                base2, torque2 = base, torque
            else:
                base3, torque3 = base, torque
        c0 = base0 + scale * torque0
        c1 = base1 + scale * torque1
        c2 = base2 + scale * torque2
        c3 = base3 + scale * torque3
        if fence_on:
            # Under the fence roll and pitch come first; yaw gets what the rotors' ranges leave.
            yaw_scale = 1.0
            for r in range(4):
                row = C_MIXER + 4 * r
                lo = const[i, C_LOW + r]
                hi = const[i, C_HIGH + r]
                command = c0 if r == 0 else c1 if r == 1 else c2 if r == 2 else c3
                torque = const[i, row + 3] * tz
                if command + yaw_scale * torque > hi:
                    yaw_scale = max((hi - command) / torque, 0.0)
                elif command + yaw_scale * torque < lo:
                    yaw_scale = max((lo - command) / torque, 0.0)
            c0 += yaw_scale * const[i, C_MIXER + 3] * tz
            c1 += yaw_scale * const[i, C_MIXER + 7] * tz
            c2 += yaw_scale * const[i, C_MIXER + 11] * tz
            c3 += yaw_scale * const[i, C_MIXER + 15] * tz
        if lag_on:
            state[i, S_ROTOR] += alpha * (c0 - state[i, S_ROTOR])
            state[i, S_ROTOR + 1] += alpha * (c1 - state[i, S_ROTOR + 1])
            state[i, S_ROTOR + 2] += alpha * (c2 - state[i, S_ROTOR + 2])
            state[i, S_ROTOR + 3] += alpha * (c3 - state[i, S_ROTOR + 3])
            c0, c1 = state[i, S_ROTOR], state[i, S_ROTOR + 1]
            c2, c3 = state[i, S_ROTOR + 2], state[i, S_ROTOR + 3]
        if ground_on:
            # Ground effect: each rotor's extra thrust (gain − 1)·T as a body wrench, rotated
            # to the world and added as an external force (ctrlrange would clip it).
            height = qpos[k, a + 2]
            radius = gains[G_ROTOR_RADIUS]
            f0 = f1 = f2 = f3 = f4 = f5 = 0.0
            for r in range(4):
                command = c0 if r == 0 else c1 if r == 1 else c2 if r == 2 else c3
                p = C_ROTOR_POS + 3 * r
                rotor_z = height + r20 * const[i, p] + r21 * const[i, p + 1] + r22 * const[i, p + 2]
                extra = (_ground_effect_gain(rotor_z, radius) - 1.0) * command
                w = C_ROTOR_WRENCH + 6 * r
                f0 += extra * const[i, w]
                f1 += extra * const[i, w + 1]
                f2 += extra * const[i, w + 2]
                f3 += extra * const[i, w + 3]
                f4 += extra * const[i, w + 4]
                f5 += extra * const[i, w + 5]
            xfrc[k, body, 0] += r00 * f0 + r01 * f1 + r02 * f2
            xfrc[k, body, 1] += r10 * f0 + r11 * f1 + r12 * f2
            xfrc[k, body, 2] += r20 * f0 + r21 * f1 + r22 * f2
            xfrc[k, body, 3] = r00 * f3 + r01 * f4 + r02 * f5
            xfrc[k, body, 4] = r10 * f3 + r11 * f4 + r12 * f5
            xfrc[k, body, 5] = r20 * f3 + r21 * f4 + r22 * f5
        ctrl[k, index[i, I_ACT]] = c0
        ctrl[k, index[i, I_ACT + 1]] = c1
        ctrl[k, index[i, I_ACT + 2]] = c2
        ctrl[k, index[i, I_ACT + 3]] = c3


def stopping_distance(speed, acceleration, lag):
    """Metres a drone moving at ``speed`` (m/s, ≥ 0) covers before it stops: it reacts after
    ``lag`` s, then brakes at ``acceleration`` (m/s²), d = v·τ + v²/(2a).  Numbers or arrays."""
    return speed * lag + speed**2 / (2.0 * acceleration)


def stopping_speed(distance, acceleration, lag):
    """The largest speed (m/s) from which a drone stops within ``distance`` (m, ≥ 0): d = v·τ +
    v²/(2a) (:func:`stopping_distance`) solved for v.  Numbers or arrays."""
    return acceleration * (np.sqrt(lag * lag + 2.0 * distance / acceleration) - lag)


_stopping_speed = stopping_speed
"""What the kernel calls: :func:`kernel` compiles it in place, ``stopping_speed`` stays Python."""


def _fenced(setpoint, position, low, high, braking, lag, gain):
    """One axis of ``DroneDynamics.fence``, in its order of operations."""
    room_high = max(high - position, 0.0)
    room_low = max(position - low, 0.0)
    up = min(_stopping_speed(room_high, braking, lag), gain * room_high)
    down = min(_stopping_speed(room_low, braking, lag), gain * room_low)
    return min(max(setpoint, -down), up)


GUARD_SLACK = 0.02
"""m: the guard reads a room below this (the drone is at or past the fence line) as this much,
so that a slow drone there is left to the fence's setpoint cap instead of a full kick."""


def _guard(position, velocity, low, high, deceleration, limit, lag):
    """One axis of the fence's guard (``DroneDynamics.GUARD_LAG``): the signed acceleration
    (m/s²) the axis must at least command, or 0 where the guard is off.  The room left after
    ``lag`` s at the measured ``velocity`` toward a face must stop it at ``deceleration``; where
    it cannot, the guard asks for v² / 2·room, at most ``limit``."""
    if velocity > 0.0:
        room = high - position - velocity * lag
        speed = velocity
    elif velocity < 0.0:
        room = position - low + velocity * lag
        speed = -velocity
    else:
        return 0.0
    need = speed * speed / (2.0 * max(room, GUARD_SLACK))
    if need < deceleration:
        return 0.0
    need = min(need, limit)
    return -need if velocity > 0.0 else need


def _tilt_limited(ax, ay, bx, by, tilt_cap):
    """The horizontal acceleration (ax, ay) within the tilt ``tilt_cap`` (m/s²), the guard's
    braking (bx, by; 0 where an axis is not braked) first: a braking axis commands at least
    its deceleration and keeps it within the tilt, the other axis gets what the tilt leaves."""
    if bx != 0.0 or by != 0.0:
        if bx > 0.0:
            ax = max(ax, min(bx, tilt_cap))
        elif bx < 0.0:
            ax = min(ax, max(bx, -tilt_cap))
        if by > 0.0:
            ay = max(ay, min(by, tilt_cap))
        elif by < 0.0:
            ay = min(ay, max(by, -tilt_cap))
        if by == 0.0:
            ax = min(max(ax, -tilt_cap), tilt_cap)
            spare = math.sqrt(tilt_cap * tilt_cap - ax * ax)
            ay = min(max(ay, -spare), spare)
        elif bx == 0.0:
            ay = min(max(ay, -tilt_cap), tilt_cap)
            spare = math.sqrt(tilt_cap * tilt_cap - ay * ay)
            ax = min(max(ax, -spare), spare)
    horizontal = math.hypot(ax, ay)
    if horizontal > tilt_cap:
        ax, ay = ax * tilt_cap / horizontal, ay * tilt_cap / horizontal
    return ax, ay


def ground_effect_gain(height, radius):
    """Cheeseman–Bennett thrust factor 1 / (1 − (R / 4z)²) of a rotor of radius ``radius``
    (R) ``height`` m (z) above the floor, with z held ≥ R/2 (the formula diverges at z = R/4;
    the gain stays ≤ 4/3)."""
    ratio = radius / (4.0 * max(height, 0.5 * radius))
    return 1.0 / (1.0 - ratio * ratio)


_ground_effect_gain = ground_effect_gain
"""What the kernel calls (compiled in place by :func:`kernel`)."""


@functools.cache
def kernel():
    """``control_step`` compiled by numba (cached on disk: a few seconds the first time on a
    machine, a fraction of a second after); a ValueError where numba is not installed."""
    if not NUMBA:
        raise ValueError("the compiled quadrotor controller needs numba (pip install numba)")
    import numba

    global _fenced, _guard, _tilt_limited, _stopping_speed, _ground_effect_gain
    _stopping_speed = numba.njit(cache=True, inline="always")(_stopping_speed)
    _ground_effect_gain = numba.njit(cache=True, inline="always")(_ground_effect_gain)
    _fenced = numba.njit(cache=True, inline="always")(_fenced)
    _guard = numba.njit(cache=True, inline="always")(_guard)
    _tilt_limited = numba.njit(cache=True, inline="always")(_tilt_limited)
    return numba.njit(cache=True)(control_step)


def empty_noise(drones: int) -> np.ndarray:
    """A gust-noise block with no rows: nothing drawn yet (or no gusts: never read)."""
    return np.zeros((0, 3 * drones))
