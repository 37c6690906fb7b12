"""Equations of motion: the rigid dummy (1 DOF) and the driven body (4 DOF).

Both share the support-base contact: the front (toe) and back contacts of a rigid base of
length ``L`` ride the track, so the base orientation is that of the chord between them. The
toe's track coordinate ``sigma`` (m) fixes the base pose; a *configuration* ``(toe_piece,
back_piece)`` says which analytic track piece each contact is on. Contact forces are two
normal forces ``N_f``, ``N_b`` (N, bilateral: a negative value is reported, never hidden) with
Coulomb friction ``c_f N`` opposing sliding along the track at each contact.

Sign conventions (MODEL.md section 2): x downhill, y up, angles and moments counter-clockwise
positive (= backward); joint moments + = extension.

Rigid dummy: the body is one rigid body whose pose is a function of ``sigma`` alone. The
unknowns ``(sigma_dd, N_f, N_b)`` follow from whole-body Newton-Euler (a 3x3 linear system,
solved by Cramer's rule); joint moments then follow by inverse dynamics up the chain.

Driven body: generalised coordinates ``q = (sigma, ankle, knee, hip)`` (m, rad). The foot is
written in maximal coordinates ``z = (x_toe, y_toe, phi, ankle, knee, hip)``; the track
constraint ``z = Z(q)`` is substituted, and the six z-equations give ``q_dd`` and the two
normal forces (a 6x6 system). The posture-holding moment solves the same system with the
joint accelerations set to zero and the three joint moments unknown.
"""

from __future__ import annotations

import math

import numpy as np

from .hill import CURVE, Track

G = 9.81


def foot_kinematics(track: Track, length: float, config: tuple[int, int], sigma: float):
    """Pose of the support base and its derivatives with respect to sigma.

    Args:
        track: the evaluated in-run profile.
        length: support-base (chord) length L (m).
        config: ``(toe_piece, back_piece)``, the analytic pieces used for each contact.
        sigma: toe track coordinate (m).

    Returns:
        ``(xf, yf, tfx, tfy, kf, xb, yb, tbx, tby, kb, sbp, ux, uy, dphi, ddphi)``: toe position
        (m), tangent and curvature (1/m); back position, tangent, curvature; ``sbp`` =
        d(sigma_back)/d(sigma); unit base direction u (back -> toe); d(phi)/d(sigma) (rad/m) and
        d2(phi)/d(sigma)2 (rad/m^2).
    """
    toe_piece, back_piece = config
    vector = isinstance(sigma, np.ndarray)
    xp = np if vector else math
    xf, yf, tfx, tfy, kf = track.point(toe_piece, sigma)
    if toe_piece == back_piece and (toe_piece != CURVE or not track.cubic):
        if toe_piece == CURVE:  # both on the circle: the chord subtends 2 asin(L / 2r)
            xb, yb, tbx, tby, kb = track.point(CURVE, sigma - 2.0 * track.radius * math.asin(0.5 * length
                                                                                          / track.radius))
        else:
            xb, yb, tbx, tby, kb = xf - length * tfx, yf - length * tfy, tfx, tfy, 0.0
    else:
        # Newton on |P_toe - P(sb)|^2 = L^2 from a deterministic start (no warm start, so a
        # restored state continues bitwise identically).
        sb = sigma - length
        for _ in range(12):
            xb, yb, tbx, tby, kb = track.point(back_piece, sb)
            dx, dy = xf - xb, yf - yb
            step = (dx * dx + dy * dy - length * length) / (-2.0 * (dx * tbx + dy * tby))
            sb -= step
            if (np.max(np.abs(step)) if vector else abs(step)) < 1e-13:
                break
        xb, yb, tbx, tby, kb = track.point(back_piece, sb)
    dx, dy = xf - xb, yf - yb
    chord = xp.sqrt(dx * dx + dy * dy)
    ux, uy = dx / chord, dy / chord
    wx, wy = -uy, ux
    sbp = (dx * tfx + dy * tfy) / (dx * tbx + dy * tby)
    cpx, cpy = tfx - tbx * sbp, tfy - tby * sbp
    dphi = (wx * cpx + wy * cpy) / chord
    # Second derivative of the chord c'' = kf nf - kb nb sbp^2 - tb sbpp, with u.c'' = -L dphi^2.
    k2 = kb * sbp * sbp
    qx, qy = -kf * tfy + k2 * tby, kf * tfx - k2 * tbx
    sbpp = (ux * qx + uy * qy + chord * dphi * dphi) / (ux * tbx + uy * tby)
    ddphi = (wx * (qx - tbx * sbpp) + wy * (qy - tby * sbpp)) / chord
    return xf, yf, tfx, tfy, kf, xb, yb, tbx, tby, kb, sbp, ux, uy, dphi, ddphi


def air_force(q_area, length_width, depth_width, ex, ey, vx, vy, lift_ratio, nx, ny):
    """Drag and lift on one segment.

    Args:
        q_area: 0.5 rho c_d (kg/m^3).
        length_width: segment length x width (m^2); area factor for flow across the axis.
        depth_width: depth x width (m^2); area factor for flow along the axis.
        ex, ey: unit segment axis.
        vx, vy: segment CoM velocity relative to the air (m/s).
        lift_ratio: lift / drag.
        nx, ny: the side lift points to (away from the track).

    Returns:
        ``(dx, dy, lx, ly)``: drag and lift vectors (N).
    """
    # A |v| = lw |e x v| + dw |e . v|, so no division by |v| is needed.
    area_speed = length_width * abs(ex * vy - ey * vx) + depth_width * abs(ex * vx + ey * vy)
    k = q_area * area_speed
    dx, dy = -k * vx, -k * vy
    # Lift is normal to the flow, on the side of n (away from the track).
    sign = k * lift_ratio
    sign = sign * (1.0 - 2.0 * ((-vy * nx + vx * ny) < 0.0))
    return dx, dy, -vy * sign, vx * sign


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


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
        self.inertia = lay["inertia"]
        self.cx, self.cy = lay["com"]
        # Per segment: mass, inertia, CoM (foot frame), axis (cos, sin), area factors.
        self.seg = []
        for s, (bx, by), th in zip(body.segments, lay["coms"], lay["theta"], strict=True):
            lw = s.length * s.width if s.name != "foot" else 0.0
            self.seg.append((s.mass, s.inertia, bx, by, math.cos(th), math.sin(th), lw, s.depth * s.width))
        # Sub-chains above each joint (ankle: leg+thigh+UB; knee: thigh+UB; hip: UB): joint point,
        # mass, CoM offset from the joint and inertia about the joint (foot frame; rigid posture).
        self.points = (lay["ankle"], lay["knee"], lay["hip"], lay["head"])  # foot frame (m)
        self.subchains = []
        for j, point in enumerate((lay["ankle"], lay["knee"], lay["hip"])):
            above = self.seg[j + 1:]
            m_sub = sum(g[0] for g in above)
            cx_sub = sum(g[0] * (g[2] - point[0]) for g in above) / m_sub
            cy_sub = sum(g[0] * (g[3] - point[1]) for g in above) / m_sub
            i_sub = sum(g[1] + g[0] * ((g[2] - point[0]) ** 2 + (g[3] - point[1]) ** 2) for g in above)
            self.subchains.append((j + 1, point[0], point[1], m_sub, cx_sub, cy_sub, i_sub))

    def evaluate(self, config, sigma, v, wind_x, wind_y, full=False):
        """Dynamics at toe coordinate ``sigma`` (m) and speed ``v`` (m/s).

        Returns ``(sigma_dd, dissipated_power)`` (m/s^2, W), or with ``full`` a dict of
        every output quantity (SI, rad).
        """
        (xf, yf, tfx, tfy, kf, xb, yb, tbx, tby, kb, sbp, ux, uy, dphi, ddphi) = foot_kinematics(
            self.track, self.L, config, sigma)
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
            if full:
                air.append((dx, dy, lx, ly, vx, vy))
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
        a31, a32, a33 = inertia * dphi, -_cross(rfx, rfy, ffx, ffy), -_cross(rbx, rby, fbx, fby)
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
        if not full:
            return sdd, pdiss
        return self._outputs(locals())

    def _outputs(self, k):
        """Every output quantity from the evaluated state (SI, rad); ``k`` holds the locals.

        Joint moments from the moment balance of each rigid sub-chain about its lower joint:
        tau_j = alpha I_j + M_j r_cj x (a_j - g) - sum_k r_kj x F_air,k, with a_j the joint
        point's acceleration (an independent route from the driven body's 6x6 solve).
        """
        ux, uy, wx, wy, xf, yf = k["ux"], k["uy"], k["wx"], k["wy"], k["xf"], k["yf"]
        v, v2, sdd, dphi, ddphi = k["v"], k["v2"], k["sdd"], k["dphi"], k["ddphi"]
        tfx, tfy, kf, nfx, nfy = k["tfx"], k["tfy"], k["kf"], k["nfx"], k["nfy"]
        nf, nb, cf, air = k["nf"], k["nb"], self.c_f, k["air"]
        cx, cy = self.cx, self.cy
        xp = np if isinstance(v, np.ndarray) else math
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
            for seg, (dx, dy, lx, ly, _vx, _vy) in zip(self.seg[first:], air[first:]):
                ox, oy = seg[2] - bjx, seg[3] - bjy
                rkx, rky = ox * ux + oy * wx, ox * uy + oy * wy
                tau -= rkx * (dy + ly) - rky * (dx + lx)
            taus.append(tau)
        # CCW torque from below on the sub-chain -> extension moment (MODEL.md 2): ankle +M_a on
        # the leg; knee -M_k on the thigh; hip +M_h on the upper body.
        ankle_m, knee_m, hip_m = taus[0], -taus[1], taus[2]
        xc, yc = xf + cx * ux + cy * wx, yf + cx * uy + cy * wy
        vxc, vyc = k["ax"] * v, k["ay"] * v
        rfx, rfy, rbx, rby = k["rfx"], k["rfy"], k["rbx"], k["rby"]
        tbx, tby = k["tbx"], k["tby"]
        m_normal = _cross(rfx, rfy, nfx, nfy) * nf + _cross(rbx, rby, -tby, tbx) * nb
        m_fric = -cf * (_cross(rfx, rfy, tfx, tfy) * nf + _cross(rbx, rby, tbx, tby) * nb)
        n_total = nf + nb
        drag = (air[0][0] + air[1][0] + air[2][0] + air[3][0], air[0][1] + air[1][1] + air[2][1] + air[3][1])
        lift = (air[0][2] + air[1][2] + air[2][2] + air[3][2], air[0][3] + air[1][3] + air[2][3] + air[3][3])
        m = self.mass
        joints = {}
        for name, (bx, by) in zip(("ankle", "knee", "hip", "head"), self.points):
            joints["x_" + name] = xf + bx * ux + by * wx
            joints["y_" + name] = yf + bx * uy + by * wy
        return {
            **joints,
            "x_toe": xf, "y_toe": yf, "speed": v,
            "x_com": xc, "y_com": yc, "vx_com": vxc, "vy_com": vyc,
            "foot_angle": np.arctan2(uy, ux) if xp is np else math.atan2(uy, ux),
            "normal_force": n_total, "normal_force_front": nf, "normal_force_back": nb,
            "friction_force": cf * n_total,
            "drag_force": xp.hypot(*drag), "lift_force": xp.hypot(*lift),
            "cop_from_toe": self.L * nb / n_total, "cop_arm": m_normal / n_total,
            "moment_normal": m_normal, "moment_friction": m_fric, "moment_air": k["mair"],
            "moment_total": m_normal + m_fric + k["mair"], "angular_momentum": self.inertia * omega,
            "ankle_moment": ankle_m, "knee_moment": knee_m, "hip_moment": hip_m,
            "mechanical_energy": 0.5 * m * (vxc * vxc + vyc * vyc) + 0.5 * self.inertia * omega * omega
            + m * G * yc,
        }


#: d(theta_segment)/dz for z = (x_toe, y_toe, phi, ankle, knee, hip); theta = Theta z + offsets.
_THETA = np.array([[0, 0, 1, 0, 0, 0], [0, 0, 1, 1, 0, 0], [0, 0, 1, 1, -1, 0], [0, 0, 1, 1, -1, 1]], dtype=float)
_THETA_OFFSET = np.array([0.0, 0.0, math.pi, 0.0])


class DrivenBody:
    """The driven body: four degrees of freedom ``q = (sigma, ankle, knee, hip)`` (m, rad).

    Args: as :class:`RigidDummy`, without the posture (it is part of the state).
    """

    def __init__(self, track, body, c_d, c_f, lift_ratio, air_density):
        self.track, self.body = track, body
        self.L = body.contact_length
        self.c_f, self.lift_ratio = c_f, lift_ratio
        self.q_area = 0.5 * air_density * c_d
        segs = body.segments
        self.masses = np.array([s.mass for s in segs])
        self.inertias = np.array([s.inertia for s in segs])
        self.lw = np.array([0.0] + [s.length * s.width for s in segs[1:]])
        self.dw = np.array([s.depth * s.width for s in segs])
        self.mass = body.total_mass
        foot, leg, thigh, ub = segs
        # Arms of each segment CoM (rows) along each segment angle (columns): length along
        # that segment's axis; the foot column holds foot-frame vectors handled separately.
        self.chain = np.array([[0.0, 0.0, 0.0], [leg.com, 0.0, 0.0], [leg.length, thigh.com, 0.0],
                               [leg.length, thigh.length, ub.com]])
        self.foot_points = np.array([body.foot_com, body.ankle, body.ankle, body.ankle])  # foot-frame arm
        self.lengths = (leg.length, thigh.length, ub.length)

    def solve(self, config, q, qd, tau, wind_x, wind_y, hold):
        """Accelerations, contact forces and joint moments.

        Args:
            config: ``(toe_piece, back_piece)``.
            q, qd: coordinates (m, rad) and rates (m/s, rad/s), length 4.
            tau: joint moments (ankle, knee, hip) (N m), added to the holding moment if ``hold``.
            wind_x, wind_y: wind velocity (m/s).
            hold: offset mode: joint moment = posture-holding moment + ``tau``.

        Returns:
            dict with ``qdd``, ``nf``, ``nb``, ``tau`` (applied joint moments) and the kinematic
            and force quantities needed for the outputs (SI, rad).
        """
        sigma, sd = q[0], qd[0]
        (xf, yf, tfx, tfy, kf, xb, yb, tbx, tby, kb, sbp, ux, uy, dphi, ddphi) = foot_kinematics(
            self.track, self.L, config, sigma)
        phi = math.atan2(uy, ux)
        u = np.array([ux, uy])
        w = np.array([-uy, ux])
        t_f, n_f = np.array([tfx, tfy]), np.array([-tfy, tfx])
        t_b, n_b = np.array([tbx, tby]), np.array([-tby, tbx])
        zd = np.array([tfx * sd, tfy * sd, dphi * sd, qd[1], qd[2], qd[3]])
        theta = _THETA @ np.array([0.0, 0.0, phi, q[1], q[2], q[3]]) + _THETA_OFFSET
        thd = _THETA @ zd
        e = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # (4, 2) segment axes
        ep = np.stack([-e[:, 1], e[:, 0]], axis=1)  # perpendiculars
        # Foot-frame arms in the world, their perpendiculars.
        fp = self.foot_points[:, :1] * u + self.foot_points[:, 1:] * w  # (4, 2)
        fpp = self.foot_points[:, :1] * w - self.foot_points[:, 1:] * u
        pos = np.array([xf, yf]) + fp + self.chain @ e[1:]
        # Jacobians d X_k / dz (4, 2, 6) and bias accelerations (4, 2).
        jac = np.zeros((4, 2, 6))
        jac[:, 0, 0] = jac[:, 1, 1] = 1.0
        per = np.concatenate([fpp[:, None, :], self.chain[:, :, None] * ep[None, 1:, :]], axis=1)  # (4, 4, 2)
        jac += np.einsum("kmi,mj->kij", per, _THETA)
        arms = np.concatenate([fp[:, None, :], self.chain[:, :, None] * e[None, 1:, :]], axis=1)
        bias = -np.einsum("kmi,m->ki", arms, thd**2)
        vel = jac @ zd
        # Air forces per segment.
        fair = np.zeros((4, 2))
        drag = np.zeros(2)
        lift = np.zeros(2)
        for i in range(4):
            dx, dy, lx, ly = air_force(self.q_area, self.lw[i], self.dw[i], e[i, 0], e[i, 1], vel[i, 0] - wind_x,
                                       vel[i, 1] - wind_y, self.lift_ratio, w[0], w[1])
            fair[i] = (dx + lx, dy + ly)
            drag += (dx, dy)
            lift += (lx, ly)
        m = self.masses
        mass_z = np.einsum("k,kia,kib->ab", m, jac, jac) + np.einsum("k,ka,kb->ab", self.inertias, _THETA, _THETA)
        force = fair + m[:, None] * np.array([0.0, -G])
        q_ext = np.einsum("kia,ki->a", jac, force) - np.einsum("k,kia,ki->a", m, jac, bias)
        # Minimal coordinates: z = Z(q), zdd = T qdd + b.
        tmat = np.zeros((6, 4))
        tmat[:, 0] = (tfx, tfy, dphi, 0.0, 0.0, 0.0)
        tmat[3:, 1:] = np.eye(3)
        bvec = np.array([kf * n_f[0] * sd * sd, kf * n_f[1] * sd * sd, ddphi * sd * sd, 0.0, 0.0, 0.0])
        cf = self.c_f
        jt = np.zeros((2, 6))
        jt[0, 0] = jt[1, 1] = 1.0
        jb = jt.copy()
        jb[:, 2] = -self.L * w
        col_f = jt.T @ (n_f - cf * t_f)
        col_b = jb.T @ (n_b - cf * t_b)
        mt = mass_z @ tmat
        rhs = q_ext - mass_z @ bvec
        sel = np.zeros((6, 3))
        sel[3:, :] = np.eye(3)
        tau = np.asarray(tau, dtype=float)
        if hold:
            # Holding moment: joint accelerations zero, joint moments unknown.
            a_hold = np.column_stack([mt[:, 0], -col_f, -col_b, -sel])
            x = np.linalg.solve(a_hold, rhs)
            tau = x[3:] + tau
        a_dyn = np.column_stack([mt, -col_f, -col_b])
        x = np.linalg.solve(a_dyn, rhs + sel @ tau)
        qdd, nf, nb = x[:4], x[4], x[5]
        ankle = np.array([xf, yf]) + fp[1]
        knee = ankle + self.lengths[0] * e[1]
        hip = knee + self.lengths[1] * e[2]
        joints = {"ankle": ankle, "knee": knee, "hip": hip, "head": hip + self.lengths[2] * e[3]}
        return {"joints": joints, "qdd": qdd, "nf": nf, "nb": nb, "tau": tau, "theta": theta, "thd": thd, "pos": pos,
                "vel": vel, "fair": fair, "drag": drag, "lift": lift, "toe": (xf, yf), "t_f": t_f,
                "n_f": n_f, "t_b": t_b, "n_b": n_b, "back": (xb, yb), "sbp": sbp, "phi": phi}

    def evaluate(self, config, q, qd, tau, wind_x, wind_y, hold, full=False):
        """State derivative pieces ``(qdd, dissipated_power)``, or with ``full`` every output (SI, rad)."""
        r = self.solve(config, q, qd, tau, wind_x, wind_y, hold)
        sd = qd[0]
        cf, nf, nb = self.c_f, r["nf"], r["nb"]
        pdiss = cf * (nf + nb * r["sbp"]) * sd - float(np.sum(r["fair"] * r["vel"]))
        if not full:
            return r["qdd"], pdiss
        m = self.masses
        pos, vel = r["pos"], r["vel"]
        xc = m @ pos / self.mass
        vc = m @ vel / self.mass
        rel, vrel = pos - xc, vel - vc
        ang = float(self.inertias @ r["thd"] + m @ (rel[:, 0] * vrel[:, 1] - rel[:, 1] * vrel[:, 0]))
        rf = np.array(r["toe"]) - xc
        rb = np.array(r["back"]) - xc
        m_normal = _cross(*rf, *r["n_f"]) * nf + _cross(*rb, *r["n_b"]) * nb
        m_fric = -cf * (_cross(*rf, *r["t_f"]) * nf + _cross(*rb, *r["t_b"]) * nb)
        m_air = float(np.sum(rel[:, 0] * r["fair"][:, 1] - rel[:, 1] * r["fair"][:, 0]))
        n_total = nf + nb
        energy = 0.5 * float(m @ np.sum(vel**2, axis=1) + self.inertias @ r["thd"] ** 2) + G * float(m @ pos[:, 1])
        joints = {f"{axis}_{name}": float(p[i]) for name, p in r["joints"].items() for i, axis in enumerate("xy")}
        return {
            **joints,
            "x_toe": r["toe"][0], "y_toe": r["toe"][1], "speed": sd,
            "x_com": xc[0], "y_com": xc[1], "vx_com": vc[0], "vy_com": vc[1],
            "foot_angle": r["phi"],
            "normal_force": n_total, "normal_force_front": nf, "normal_force_back": nb,
            "friction_force": cf * n_total,
            "drag_force": float(np.hypot(*r["drag"])), "lift_force": float(np.hypot(*r["lift"])),
            "cop_from_toe": self.L * nb / n_total if n_total != 0.0 else math.nan,
            "cop_arm": m_normal / n_total if n_total != 0.0 else math.nan,
            "moment_normal": m_normal, "moment_friction": m_fric, "moment_air": m_air,
            "moment_total": m_normal + m_fric + m_air, "angular_momentum": ang,
            "ankle_moment": r["tau"][0], "knee_moment": r["tau"][1], "hip_moment": r["tau"][2],
            "mechanical_energy": energy,
        }
