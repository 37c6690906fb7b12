"""The rigid dummy (1 DOF): the posture locked, the whole body one rigid body riding the track.

Its pose is a function of the toe's track coordinate ``sigma`` alone. The unknowns
``(sigma_dd, N_f, N_b)`` follow from whole-body Newton-Euler (a 3x3 linear system, solved by
Cramer's rule); the joint moments then follow by inverse dynamics up the chain (the moment balance
of each rigid sub-chain about its lower joint), an independent route from the driven body's.

Sign conventions: x downhill, y up, angles and moments counter-clockwise positive (= backward);
joint moments + = extension. Contact forces are two normal forces (N, a negative value means the
contact pulls: the model then ends the run as "lost contact") with Coulomb friction ``c_f N`` at
each contact opposing the sliding, which is always forward while the run lasts.

Everything here works on floats or, for the outputs, on numpy arrays of sigma and v (vectorised
output evaluation of a whole run).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .contact import BasePose, base_pose
from .forces import G, air_force, cross, load_outputs
from .interface import OUTPUT_NAMES, TAKEOFF

_DEG = 180.0 / math.pi
#: The order of :meth:`RigidDummy.row`'s values: the interface's output table (checked at import).
ROW_ORDER = (
    "distance", "x_toe", "y_toe", "speed", "x_com", "y_com", "vx_com", "vy_com", "foot_angle", "ankle_angle",
    "knee_angle", "hip_angle", "ankle_rate", "knee_rate", "hip_rate", "normal_force", "normal_force_front",
    "normal_force_back", "friction_force", "drag_force", "lift_force", "cop_from_toe", "cop_arm", "cop_on_base",
    "moment_normal", "moment_friction", "moment_air", "moment_total", "angular_momentum", "ankle_moment",
    "knee_moment", "hip_moment", "mechanical_energy", "dissipated_energy", "phase", "contact_events", "takeoff",
    "takeoff_time", "takeoff_speed", "x_ankle", "y_ankle", "x_knee", "y_knee", "x_hip", "y_hip", "x_head",
    "y_head", "outcome", "outcome_time", "joint_work", "ankle_limit_moment", "knee_limit_moment",
    "hip_limit_moment", "clearance", "air_force_x_foot", "air_force_y_foot", "air_force_x_leg", "air_force_y_leg",
    "air_force_x_thigh", "air_force_y_thigh", "air_force_x_upper_body", "air_force_y_upper_body",
    "contact_force_x_front", "contact_force_y_front", "contact_force_x_back", "contact_force_y_back",
)
if ROW_ORDER != OUTPUT_NAMES:
    raise ImportError("RigidDummy.row no longer follows the output table: update ROW_ORDER and row() together")


class RigidKinetics(NamedTuple):
    """Everything :meth:`RigidDummy.kinetics` solved, for the outputs (SI; floats or arrays)."""

    pose: BasePose
    v: float
    sdd: float  # toe acceleration along the track (m/s^2)
    nf: float  # front (toe) normal force (N)
    nb: float  # back normal force (N)
    mair: float  # moment of the air forces about the CoM (N m)
    air: list  # per segment (drag x, drag y, lift x, lift y) (N)
    ax: float  # d(x_com)/d(sigma)
    ay: float  # d(y_com)/d(sigma)


class RigidDummy:
    """The rigid dummy: posture locked, one degree of freedom.

    Args:
        track: evaluated in-run profile.
        body: :class:`~skijump_fmu.body.Body`.
        posture: interior joint angles (ankle, knee, hip) (rad).
        c_d, c_f, lift_ratio, air_density: force parameters (1, 1, 1, kg/m^3).
    """

    def __init__(self, track, body, posture, c_d, c_f, lift_ratio, air_density):
        self.track, self.body = track, body
        self.L = body.contact_length
        self.c_f, self.lift_ratio = c_f, lift_ratio
        self.q_area = 0.5 * air_density * c_d
        lay = body.layout(*posture)
        self.layout = lay
        self.mass = body.total_mass
        self.inertia = lay.inertia
        self.cx, self.cy = lay.com
        # Per segment: mass, inertia, CoM (foot frame), axis (cos, sin), area factors.
        self.seg = []
        for s, (bx, by), th in zip(body.segments, lay.coms, lay.theta, strict=True):
            lw = s.length * s.width if s.name != "foot" else 0.0
            self.seg.append((s.mass, s.inertia, bx, by, math.cos(th), math.sin(th), lw, s.depth * s.width))
        # The same per segment for rhs: CoM, axis, area factors, and the CoM's offset from the body's CoM.
        self._air_segments = tuple((g[2], g[3], g[4], g[5], g[6], g[7], g[2] - self.cx, g[3] - self.cy)
                                   for g in self.seg)
        self._weight = self.mass * G  # N
        # _solve's constants in one tuple: one attribute look-up per call instead of ten (the hot path)
        self._solve_constants = (self.q_area, self.lift_ratio, self.cx, self.cy, self.c_f, self.L, self.mass,
                                 self.inertia, self._weight, self._air_segments)
        # Sub-chains above each joint (ankle: leg+thigh+UB; knee: thigh+UB; hip: UB): joint point,
        # mass, CoM offset from the joint and inertia about the joint (foot frame; rigid posture).
        self.points = (lay.ankle, lay.knee, lay.hip, lay.head)  # foot frame (m)
        self.subchains = []
        for j, point in enumerate((lay.ankle, lay.knee, lay.hip)):
            above = self.seg[j + 1:]
            m_sub = sum(g[0] for g in above)
            cx_sub = sum(g[0] * (g[2] - point[0]) for g in above) / m_sub
            cy_sub = sum(g[0] * (g[3] - point[1]) for g in above) / m_sub
            i_sub = sum(g[1] + g[0] * ((g[2] - point[0]) ** 2 + (g[3] - point[1]) ** 2) for g in above)
            self.subchains.append((j + 1, point[0], point[1], m_sub, cx_sub, cy_sub, i_sub))
        # For row: each sub-chain with the offsets of its segments' CoMs from its joint (foot frame, m).
        self._subchain_arms = tuple((bjx, bjy, m_sub, dcx, dcy, i_sub,
                                     tuple((g[2] - bjx, g[3] - bjy) for g in self.seg[first:]))
                                    for first, bjx, bjy, m_sub, dcx, dcy, i_sub in self.subchains)
        self._arms_flat = tuple(tuple(c for arm in chain[6] for c in arm) for chain in self._subchain_arms)
        self._points_flat = tuple(c for point in self.points for c in point)
        self._posture_deg = tuple(a * _DEG for a in posture)
        self._kinetic_factors = (0.5 * self.mass, 0.5 * self.inertia)  # for the mechanical energy

    def rhs(self, config, sigma, v, wind_x, wind_y):
        """The integrator's right-hand side at toe coordinate ``sigma`` (m) and speed ``v`` (m/s), floats:
        ``(sigma_dd, dissipated_power, N_f, N_b)`` (m/s^2, W, N, N).

        The hot path of every run (four calls per RK4 step): :meth:`kinetics` with ``keep_air=False``,
        inlined (:meth:`_solve`), with its constants hoisted and otherwise the same operations in the same
        order, so the same bits (tests/test_core_fast_paths.py holds the two bitwise equal).
        """
        return self._solve(base_pose(self.track, self.L, config, sigma), v, wind_x, wind_y, None)[:4]

    def acceleration(self, config, wind_x, wind_y):
        """``(sigma, v) -> (sigma_dd, dissipated_power)`` of :meth:`rhs` in ``config`` and a wind (m/s): the
        RK4 stages' function, calling :meth:`_solve` directly (one call less per stage)."""
        track, length, solve = self.track, self.L, self._solve

        def accel(sigma, v):
            return solve(base_pose(track, length, config, sigma), v, wind_x, wind_y, None)[:2]

        return accel

    def _solve(self, pose, v, wind_x, wind_y, air):
        """Scalar Newton-Euler at ``pose`` and speed ``v`` (m/s): ``(sigma_dd, dissipated_power, N_f, N_b,
        air moment about the CoM, d(x_com)/d(sigma), d(y_com)/d(sigma))`` (SI); with ``air`` a list, each
        segment's ``(drag x, drag y, lift x, lift y, air force x, air force y)`` (N) is appended to it."""
        xf, yf, tfx, tfy, kf, xb, yb, tbx, tby, kb, sbp, ux, uy, dphi, ddphi = pose
        q_area, lift_ratio, cx, cy, cf, length, m, inertia, weight, segments = self._solve_constants
        wx, wy = -uy, ux
        nfx, nfy = -tfy, tfx
        v2 = v * v
        dphi2 = dphi * dphi
        fax = fay = mair = pair = 0.0
        for bx, by, ca, sa, lw, dw, ox, oy in segments:
            vx = (tfx + dphi * (bx * wx - by * ux)) * v
            vy = (tfy + dphi * (bx * wy - by * uy)) * v
            ex, ey = ca * ux + sa * wx, ca * uy + sa * wy
            # forces.air_force, inlined
            rvx, rvy = vx - wind_x, vy - wind_y
            k = q_area * (lw * abs(ex * rvy - ey * rvx) + dw * abs(ex * rvx + ey * rvy))
            sign = k * lift_ratio
            if (-rvy * wx + rvx * wy) < 0.0:
                sign = -sign  # exactly sign * (1 - 2)
            dx, dy, lx, ly = -k * rvx, -k * rvy, -rvy * sign, rvx * sign
            fx, fy = dx + lx, dy + ly
            rx, ry = ox * ux + oy * wx, ox * uy + oy * wy
            fax += fx
            fay += fy
            mair += rx * fy - ry * fx
            pair += fx * vx + fy * vy
            if air is not None:
                air.append((dx, dy, lx, ly, fx, fy))
        # the CoM's offset from the toe and its normal, each formed once (kinetics forms them twice)
        jx, jy, px, py = cx * wx - cy * ux, cx * wy - cy * uy, cx * ux + cy * wx, cx * uy + cy * wy
        ax = tfx + dphi * jx
        ay = tfy + dphi * jy
        bxx = kf * nfx + ddphi * jx - dphi2 * px
        byy = kf * nfy + ddphi * jy - dphi2 * py
        ffx, ffy = nfx - cf * tfx, nfy - cf * tfy
        fbx, fby = -tby - cf * tbx, tbx - cf * tby
        rfx, rfy = -px, -py
        rbx, rby = rfx - length * ux, rfy - length * uy
        a11, a12, a13 = m * ax, -ffx, -fbx
        a21, a22, a23 = m * ay, -ffy, -fby
        a31, a32, a33 = inertia * dphi, -(rfx * ffy - rfy * ffx), -(rbx * fby - rby * fbx)
        r1 = fax - m * bxx * v2
        r2 = fay - weight - m * byy * v2
        r3 = mair - inertia * ddphi * v2
        c11 = a22 * a33 - a23 * a32
        c12 = a23 * a31 - a21 * a33
        c13 = a21 * a32 - a22 * a31
        det = a11 * c11 + a12 * c12 + a13 * c13
        sdd = (r1 * c11 + a12 * (a23 * r3 - r2 * a33) + a13 * (r2 * a32 - a22 * r3)) / det
        nf = (a11 * (r2 * a33 - a23 * r3) + r1 * c12 + a13 * (a21 * r3 - r2 * a31)) / det
        nb = (a11 * (a22 * r3 - r2 * a32) + a12 * (r2 * a31 - a21 * r3) + r1 * c13) / det
        return sdd, cf * (nf + nb * sbp) * v - pair, nf, nb, mair, ax, ay

    def row(self, config, y, next_event, wind_x, wind_y, sigma0, outcome, outcome_t) -> list:
        """Every output of the rigid dummy at state ``y = (sigma, v, W)`` (floats) in table order
        (:data:`ROW_ORDER`, interface units): the scalar fast path of ``Engine.values`` (the FMU reads it at
        every communication point), the same operations in the same order as :meth:`outputs` and
        ``Engine.values``, so the same bits (tests/test_core_fast_paths.py holds them equal).

        ``sigma0`` is the release point (m, for ``distance``), ``outcome`` and ``outcome_t`` (s) the run's.
        """
        sigma, v, work = y
        pose = base_pose(self.track, self.L, config, sigma)
        air = []
        sdd, _, nf, nb, mair, ax, ay = self._solve(pose, v, wind_x, wind_y, air)
        xf, yf, tfx, tfy, _, _, _, tbx, tby, _, _, ux, uy, dphi, _ = pose
        wx, wy = -uy, ux
        nfx, nfy = -tfy, tfx
        cf, length, cx, cy = self.c_f, self.L, self.cx, self.cy
        omega = dphi * v
        xc, yc = xf + cx * ux + cy * wx, yf + cx * uy + cy * wy
        vxc, vyc = ax * v, ay * v
        rfx, rfy = -(cx * ux + cy * wx), -(cx * uy + cy * wy)
        rbx, rby = rfx - length * ux, rfy - length * uy
        m_normal = (rfx * nfy - rfy * nfx) * nf + (rbx * tbx - rby * -tby) * nb
        m_fric = -cf * ((rfx * tfy - rfy * tfx) * nf + (rbx * tby - rby * tbx) * nb)
        n_total = nf + nb
        (dx0, dy0, lx0, ly0, fx0, fy0), (dx1, dy1, lx1, ly1, fx1, fy1), (dx2, dy2, lx2, ly2, fx2, fy2), \
            (dx3, dy3, lx3, ly3, fx3, fy3) = air
        ax_, ay_, kx_, ky_, hx_, hy_, dx_, dy_ = self._points_flat
        xa, ya = xf + ax_ * ux + ay_ * wx, yf + ax_ * uy + ay_ * wy
        xk, yk = xf + kx_ * ux + ky_ * wx, yf + kx_ * uy + ky_ * wy
        xh, yh = xf + hx_ * ux + hy_ * wx, yf + hx_ * uy + hy_ * wy
        xd, yd = xf + dx_ * ux + dy_ * wx, yf + dx_ * uy + dy_ * wy
        track = self.track
        clearance = min(yk - track.height_at(xk), yh - track.height_at(xh), yd - track.height_at(xd))
        ankle_m, knee_m, hip_m = self._joint_moments_scalar(pose, v, sdd, fx1, fy1, fx2, fy2, fx3, fy3)
        half_m, half_i = self._kinetic_factors
        cop = length * nb / n_total
        ankle, knee, hip = self._posture_deg
        zero = 0.0 * v
        rate = zero * _DEG
        took_off = outcome == TAKEOFF
        return [
            sigma - sigma0, xf, yf, v, xc, yc, vxc, vyc, math.atan2(uy, ux) * _DEG, ankle, knee, hip,
            rate, rate, rate, n_total, nf, nb, cf * n_total, math.hypot(dx0 + dx1 + dx2 + dx3, dy0 + dy1 + dy2 + dy3),
            math.hypot(lx0 + lx1 + lx2 + lx3, ly0 + ly1 + ly2 + ly3), cop, m_normal / n_total,
            (0.0 <= cop) & (cop <= length), m_normal, m_fric, mair, m_normal + m_fric + mair, self.inertia * omega,
            ankle_m, knee_m, hip_m,
            half_m * (vxc * vxc + vyc * vyc) + half_i * omega * omega + self._weight * yc,
            work, 3 if took_off else config[0], next_event, took_off, outcome_t if took_off else 0.0,
            float(v) if took_off else 0.0, xa, ya, xk, yk, xh, yh, xd, yd, outcome,
            outcome_t if outcome else 0.0, 0.0, zero, zero, zero, clearance,
            fx0, fy0, fx1, fy1, fx2, fy2, fx3, fy3,
            nf * (nfx - cf * tfx), nf * (nfy - cf * tfy), nb * (-tby - cf * tbx), nb * (tbx - cf * tby),
        ]

    def _joint_moments_scalar(self, pose, v, sdd, fx1, fy1, fx2, fy2, fx3, fy3):
        """:meth:`joint_moments` on floats, unrolled, from :meth:`_solve`'s pose, ``sdd`` and the air forces on
        the leg, thigh and upper body (N)."""
        ux, uy, tfx, tfy, kf, dphi, ddphi = pose[11], pose[12], pose[2], pose[3], pose[4], pose[13], pose[14]
        wx, wy = -uy, ux
        nfx, nfy = -tfy, tfx
        v2 = v * v
        alpha = dphi * sdd + ddphi * v2
        omega = dphi * v
        omega2 = omega * omega
        atx, aty = tfx * sdd + kf * nfx * v2, tfy * sdd + kf * nfy * v2
        taus = []
        for bjx, bjy, m_sub, dcx, dcy, i_sub, _ in self._subchain_arms:
            rx, ry = bjx * ux + bjy * wx, bjx * uy + bjy * wy
            ajx = atx - alpha * ry - omega2 * rx
            ajy = aty + alpha * rx - omega2 * ry + G
            rcx, rcy = dcx * ux + dcy * wx, dcx * uy + dcy * wy
            taus.append(alpha * i_sub + m_sub * (rcx * ajy - rcy * ajx))
        (l_ox, l_oy, t_ox, t_oy, u_ox, u_oy), (t_ox2, t_oy2, u_ox2, u_oy2), (u_ox3, u_oy3) = self._arms_flat
        ankle = taus[0] - ((l_ox * ux + l_oy * wx) * fy1 - (l_ox * uy + l_oy * wy) * fx1)
        ankle -= (t_ox * ux + t_oy * wx) * fy2 - (t_ox * uy + t_oy * wy) * fx2
        ankle -= (u_ox * ux + u_oy * wx) * fy3 - (u_ox * uy + u_oy * wy) * fx3
        knee = taus[1] - ((t_ox2 * ux + t_oy2 * wx) * fy2 - (t_ox2 * uy + t_oy2 * wy) * fx2)
        knee -= (u_ox2 * ux + u_oy2 * wx) * fy3 - (u_ox2 * uy + u_oy2 * wy) * fx3
        hip = taus[2] - ((u_ox3 * ux + u_oy3 * wx) * fy3 - (u_ox3 * uy + u_oy3 * wy) * fx3)
        return ankle, -knee, hip

    def kinetics(self, config, sigma, v, wind_x, wind_y, keep_air=True):
        """Newton-Euler of the whole body at ``sigma`` (m) and ``v`` (m/s); wind (m/s).

        Returns a :class:`RigidKinetics`, or with ``keep_air`` False only the tuple of :meth:`rhs`.
        """
        pose = base_pose(self.track, self.L, config, sigma)
        xf, yf, tfx, tfy, kf, xb, yb, tbx, tby, kb, sbp, ux, uy, dphi, ddphi = pose
        wx, wy = -uy, ux
        nfx, nfy = -tfy, tfx
        v2 = v * v
        dphi2 = dphi * dphi
        # Air forces at the segment CoMs; velocities from dX/dsigma = t_f + dphi (bx w - by u).
        fax = fay = mair = pair = 0.0
        cx, cy = self.cx, self.cy
        air = []
        for _m, _, bx, by, ca, sa, lw, dw in self.seg:
            vx = (tfx + dphi * (bx * wx - by * ux)) * v
            vy = (tfy + dphi * (bx * wy - by * uy)) * v
            ex, ey = ca * ux + sa * wx, ca * uy + sa * wy
            dx, dy, lx, ly = air_force(self.q_area, lw, dw, ex, ey, vx - wind_x, vy - wind_y, self.lift_ratio,
                                       wx, wy)
            fx, fy = dx + lx, dy + ly
            rx, ry = (bx - cx) * ux + (by - cy) * wx, (bx - cx) * uy + (by - cy) * wy
            fax += fx
            fay += fy
            mair += rx * fy - ry * fx
            pair += fx * vx + fy * vy
            if keep_air:
                air.append((dx, dy, lx, ly))
        # CoM kinematics: A = dXc/dsigma, B = d2Xc/dsigma2.
        ax = tfx + dphi * (cx * wx - cy * ux)
        ay = tfy + dphi * (cx * wy - cy * uy)
        bxx = kf * nfx + ddphi * (cx * wx - cy * ux) - dphi2 * (cx * ux + cy * wx)
        byy = kf * nfy + ddphi * (cx * wy - cy * uy) - dphi2 * (cx * uy + cy * wy)
        cf = self.c_f
        ffx, ffy = nfx - cf * tfx, nfy - cf * tfy
        fbx, fby = -tby - cf * tbx, tbx - cf * tby
        rfx, rfy = -(cx * ux + cy * wx), -(cx * uy + cy * wy)
        rbx, rby = rfx - self.L * ux, rfy - self.L * uy
        m, inertia = self.mass, self.inertia
        # [m A, -f_f, -f_b; I dphi, -rf x f_f, -rb x f_b] (sdd, Nf, Nb) = rhs
        a11, a12, a13 = m * ax, -ffx, -fbx
        a21, a22, a23 = m * ay, -ffy, -fby
        a31, a32, a33 = inertia * dphi, -cross(rfx, rfy, ffx, ffy), -cross(rbx, rby, fbx, fby)
        r1 = fax - m * bxx * v2
        r2 = fay - m * G - m * byy * v2
        r3 = mair - inertia * ddphi * v2
        c11 = a22 * a33 - a23 * a32
        c12 = a23 * a31 - a21 * a33
        c13 = a21 * a32 - a22 * a31
        det = a11 * c11 + a12 * c12 + a13 * c13
        sdd = (r1 * c11 + a12 * (a23 * r3 - r2 * a33) + a13 * (r2 * a32 - a22 * r3)) / det
        nf = (a11 * (r2 * a33 - a23 * r3) + r1 * c12 + a13 * (a21 * r3 - r2 * a31)) / det
        nb = (a11 * (a22 * r3 - r2 * a32) + a12 * (r2 * a31 - a21 * r3) + r1 * c13) / det
        pdiss = cf * (nf + nb * sbp) * v - pair
        if not keep_air:
            return sdd, pdiss, nf, nb
        return RigidKinetics(pose, v, sdd, nf, nb, mair, air, ax, ay)

    def body_points(self, pose: BasePose):
        """World positions ``((x_knee, y_knee), (x_hip, y_hip), (x_head, y_head))`` (m) at a pose."""
        xf, yf, ux, uy = pose.xf, pose.yf, pose.ux, pose.uy
        return tuple((xf + bx * ux - by * uy, yf + bx * uy + by * ux) for bx, by in self.points[1:])

    def joint_moments(self, k: RigidKinetics):
        """Net joint moments ``(ankle, knee, hip)`` (N m, + = extension) by inverse dynamics.

        From the moment balance of each rigid sub-chain about its lower joint:
        tau_j = alpha I_j + M_j r_cj x (a_j - g) - sum_k r_kj x F_air,k, with a_j the joint
        point's acceleration.
        """
        p = k.pose
        ux, uy, tfx, tfy, kf, dphi, ddphi = p.ux, p.uy, p.tfx, p.tfy, p.kf, p.dphi, p.ddphi
        wx, wy = -uy, ux
        nfx, nfy = -tfy, tfx
        v, sdd = k.v, k.sdd
        v2 = v * v
        alpha = dphi * sdd + ddphi * v2
        omega = dphi * v
        # Toe acceleration and the rotation terms shared by every body point.
        atx, aty = tfx * sdd + kf * nfx * v2, tfy * sdd + kf * nfy * v2
        taus = []
        for first, bjx, bjy, m_sub, dcx, dcy, i_sub in self.subchains:
            # a_j = a_toe + alpha (J r) - omega^2 r, r = b_j rotated to the world.
            rx, ry = bjx * ux + bjy * wx, bjx * uy + bjy * wy
            ajx = atx - alpha * ry - omega * omega * rx
            ajy = aty + alpha * rx - omega * omega * ry + G
            rcx, rcy = dcx * ux + dcy * wx, dcx * uy + dcy * wy
            tau = alpha * i_sub + m_sub * (rcx * ajy - rcy * ajx)
            for seg, (dx, dy, lx, ly) in zip(self.seg[first:], k.air[first:]):
                ox, oy = seg[2] - bjx, seg[3] - bjy
                rkx, rky = ox * ux + oy * wx, ox * uy + oy * wy
                tau -= rkx * (dy + ly) - rky * (dx + lx)
            taus.append(tau)
        # CCW torque from below on the sub-chain -> extension moment: ankle +M_a on the leg;
        # knee -M_k on the thigh; hip +M_h on the upper body.
        return taus[0], -taus[1], taus[2]

    def outputs(self, config, sigma, v, wind_x, wind_y) -> dict:
        """Every physical output at ``sigma`` (m) and ``v`` (m/s), by interface name (SI, rad)."""
        k = self.kinetics(config, sigma, v, wind_x, wind_y)
        p = k.pose
        ux, uy, xf, yf, tfx, tfy, tbx, tby = p.ux, p.uy, p.xf, p.yf, p.tfx, p.tfy, p.tbx, p.tby
        wx, wy = -uy, ux
        nfx, nfy = -tfy, tfx
        nf, nb, cf, air = k.nf, k.nb, self.c_f, k.air
        cx, cy = self.cx, self.cy
        xp = np if isinstance(v, np.ndarray) else math
        ankle_m, knee_m, hip_m = self.joint_moments(k)
        omega = p.dphi * v
        xc, yc = xf + cx * ux + cy * wx, yf + cx * uy + cy * wy
        vxc, vyc = k.ax * v, k.ay * v
        rfx, rfy = -(cx * ux + cy * wx), -(cx * uy + cy * wy)
        rbx, rby = rfx - self.L * ux, rfy - self.L * uy
        m_normal = cross(rfx, rfy, nfx, nfy) * nf + cross(rbx, rby, -tby, tbx) * nb
        m_fric = -cf * (cross(rfx, rfy, tfx, tfy) * nf + cross(rbx, rby, tbx, tby) * nb)
        n_total = nf + nb
        drag = (air[0][0] + air[1][0] + air[2][0] + air[3][0], air[0][1] + air[1][1] + air[2][1] + air[3][1])
        lift = (air[0][2] + air[1][2] + air[2][2] + air[3][2], air[0][3] + air[1][3] + air[2][3] + air[3][3])
        m = self.mass
        loads = load_outputs(air, nf, nb, nfx, nfy, tfx, tfy, tbx, tby, cf)
        joints = {}
        for name, (bx, by) in zip(("ankle", "knee", "hip", "head"), self.points):
            joints["x_" + name] = xf + bx * ux + by * wx
            joints["y_" + name] = yf + bx * uy + by * wy
        return {
            **joints, **loads,
            "x_toe": xf, "y_toe": yf, "speed": v,
            "x_com": xc, "y_com": yc, "vx_com": vxc, "vy_com": vyc,
            "foot_angle": np.arctan2(uy, ux) if xp is np else math.atan2(uy, ux),
            "normal_force": n_total, "normal_force_front": nf, "normal_force_back": nb,
            "friction_force": cf * n_total,
            "drag_force": xp.hypot(*drag), "lift_force": xp.hypot(*lift),
            "cop_from_toe": self.L * nb / n_total, "cop_arm": m_normal / n_total,
            "moment_normal": m_normal, "moment_friction": m_fric, "moment_air": k.mair,
            "moment_total": m_normal + m_fric + k.mair, "angular_momentum": self.inertia * omega,
            "ankle_moment": ankle_m, "knee_moment": knee_m, "hip_moment": hip_m,
            "mechanical_energy": 0.5 * m * (vxc * vxc + vyc * vyc) + 0.5 * self.inertia * omega * omega
            + m * G * yc,
        }

