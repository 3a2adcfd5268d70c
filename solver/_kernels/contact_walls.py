"""Numba kernel for node-to-rigid-surface contact (planes, cylinders) with Coulomb friction.

Cost: O(M) per step in the M nodes the surface may touch; no search (the node
set is fixed at construction).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .contact import _coulomb, _tangent_spring

PLANE = 0
CYLINDER_OUTSIDE = 1
CYLINDER_INSIDE = 2


@njit(cache=True)
def _wall_forces(
    x, v, nodes, node_radius, node_mass, kind, p, a, cyl_radius, wall_vel,
    kn, kt, zeta, mu, dt, ut, slip, f, out_fn, out_ft, out_fd,
):
    """Penalty + friction forces of one rigid surface on a set of nodes.

    Parameters
    ----------
    x, v : (N, 3) float64 positions [m] and velocities [m/s].
    nodes : (M,) int64 nodes that may touch; node_radius, node_mass : (M,) [m], [kg].
    kind : PLANE (``a`` = unit outward normal) or CYLINDER_OUTSIDE / CYLINDER_INSIDE
        (``a`` = unit axis direction); ``p`` (3,) a point of the plane / axis at this time.
    cyl_radius : cylinder radius [m]; wall_vel : (3,) rigid velocity of the surface [m/s].
    kn, kt : normal and tangential penalty stiffness [N/m]; zeta : damping ratio;
    mu : friction coefficient; dt : time step [s].
    ut : (M, 3) tangential spring history [m]; slip : (M,) bool (both updated in place).
    f : (N, 3) forces [N], added to in place.
    out_fn : (M,) normal force [N]; out_ft, out_fd : (M, 3) friction and normal damping force
        [N] on each node. On entry they hold the previous step's forces, whose second half of
        work is booked here with this step's velocities; on return this step's.

    Returns
    -------
    (elastic_J, damping_J, friction_J, wall_input_J, fx, fy, fz) — stored energy
    now, this step's dissipation and work put in by the surface's motion, and the
    total force [N] on the nodes (the reaction on the surface is its negative).
    Dissipation and motion work are centred like the integrator's work of a force,
    ``F_n . (x_{n+1} - x_{n-1}) / 2``: half with ``v_{n-1/2}`` (this call's ``v`` and
    ``wall_vel``) and half with ``v_{n+1/2}`` at the next call (the caller adds the motion
    part of that half from the total force it returned). As in beam-beam contact.
    """
    e_el = 0.0
    e_d = 0.0
    e_f = 0.0
    w_in = 0.0
    fsx = 0.0
    fsy = 0.0
    fsz = 0.0
    for q in range(nodes.shape[0]):
        n = nodes[q]
        # second half of the previous step's damping and friction work, at v_{n+1/2}
        vx = v[n, 0] - wall_vel[0]
        vy = v[n, 1] - wall_vel[1]
        vz = v[n, 2] - wall_vel[2]
        e_d += -0.5 * (out_fd[q, 0] * vx + out_fd[q, 1] * vy + out_fd[q, 2] * vz) * dt
        e_f += -0.5 * (out_ft[q, 0] * vx + out_ft[q, 1] * vy + out_ft[q, 2] * vz) * dt
        rx = x[n, 0] - p[0]
        ry = x[n, 1] - p[1]
        rz = x[n, 2] - p[2]
        if kind == PLANE:
            gap = rx * a[0] + ry * a[1] + rz * a[2] - node_radius[q]
            nx = a[0]
            ny = a[1]
            nz = a[2]
        else:
            ax = rx * a[0] + ry * a[1] + rz * a[2]
            rx -= ax * a[0]
            ry -= ax * a[1]
            rz -= ax * a[2]
            rho = np.sqrt(rx * rx + ry * ry + rz * rz)
            if rho <= 0.0:
                out_fn[q] = 0.0
                for d in range(3):
                    out_ft[q, d] = 0.0
                    out_fd[q, d] = 0.0
                continue
            nx = rx / rho
            ny = ry / rho
            nz = rz / rho
            if kind == CYLINDER_OUTSIDE:
                gap = rho - cyl_radius - node_radius[q]
            else:
                gap = cyl_radius - rho - node_radius[q]
                nx = -nx
                ny = -ny
                nz = -nz
        if gap >= 0.0:
            e_f += 0.5 * kt * (ut[q, 0] ** 2 + ut[q, 1] ** 2 + ut[q, 2] ** 2)  # stick spring released
            out_fn[q] = 0.0
            out_ft[q, 0] = 0.0
            out_ft[q, 1] = 0.0
            out_ft[q, 2] = 0.0
            out_fd[q, 0] = 0.0
            out_fd[q, 1] = 0.0
            out_fd[q, 2] = 0.0
            ut[q, 0] = 0.0
            ut[q, 1] = 0.0
            ut[q, 2] = 0.0
            slip[q] = False
            continue
        vn = vx * nx + vy * ny + vz * nz
        c = 2.0 * zeta * np.sqrt(kn * node_mass[q])
        f_el = -kn * gap
        f_dm = -c * vn
        fn = f_el + f_dm
        if fn < 0.0:
            f_dm = -f_el
            fn = 0.0
        e_el += 0.5 * kn * gap * gap
        e_d += -0.5 * f_dm * vn * dt
        out_fn[q] = fn
        out_fd[q, 0] = f_dm * nx
        out_fd[q, 1] = f_dm * ny
        out_fd[q, 2] = f_dm * nz
        # friction
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        ux = ut[q, 0]
        uy = ut[q, 1]
        uz = ut[q, 2]
        ux, uy, uz, new2 = _tangent_spring(ux, uy, uz, nx, ny, nz)
        ftx = 0.0
        fty = 0.0
        ftz = 0.0
        if mu > 0.0:
            e_old = 0.5 * kt * new2
            ux += vtx * dt
            uy += vty * dt
            uz += vtz * dt
            ct = 2.0 * zeta * np.sqrt(kt * node_mass[q])
            ftx, fty, ftz, ux, uy, uz, slip[q] = _coulomb(ux, uy, uz, vtx, vty, vtz, kt, ct, mu * fn)
            e_new = 0.5 * kt * (ux * ux + uy * uy + uz * uz)
            e_f += -0.5 * (ftx * vtx + fty * vty + ftz * vtz) * dt - (e_new - e_old)
            e_el += e_new
        else:
            ux = 0.0
            uy = 0.0
            uz = 0.0
        ut[q, 0] = ux
        ut[q, 1] = uy
        ut[q, 2] = uz
        out_ft[q, 0] = ftx
        out_ft[q, 1] = fty
        out_ft[q, 2] = ftz
        gx = fn * nx + ftx
        gy = fn * ny + fty
        gz = fn * nz + ftz
        f[n, 0] += gx
        f[n, 1] += gy
        f[n, 2] += gz
        fsx += gx
        fsy += gy
        fsz += gz
        w_in += 0.5 * (gx * wall_vel[0] + gy * wall_vel[1] + gz * wall_vel[2]) * dt
    return e_el, e_d, e_f, w_in, fsx, fsy, fsz
