"""Contact verification cases: capstan, stick-slip, frictionless impact, seven-wire strand.

Interface (for ``solver verify``): :data:`CASES` maps a case name to a function
``run(quick: bool) -> list[dict]``; each dict follows the verification report
contract of DESIGN.md — ``case``, ``error`` (relative to the closed form),
``tolerance``, ``run_time_s``, ``passed`` — plus case parameters and the
measured and exact values. ``quick=True`` runs a reduced set (a few seconds,
used by the tests); ``quick=False`` the full parameter sweep.

Cases
-----
``capstan-rigid``, ``capstan-fibre``
    A thin fibre wrapped by θ round a rigid cylinder (``RigidCylinder``) or
    round a fixed thick fibre (beam-to-beam contact), one end under a constant
    load T1, the other pulled slowly until the fibre slides: T2/T1 = exp(μθ)
    (Euler–Eytelwein; the helix pitch is negligible). The fibre is thin
    (r / R = 2e-4) so its bending stiffness does not matter.
``stick-slip``
    A short fibre pressed on two fixed fibres by a normal load N and pulled
    along its axis by a force ramped to 2 μN: it sticks (moves < μN / k_t)
    below μN, slides above; the dissipated energy equals the friction work
    μ N × sliding distance.
``frictionless-impact``
    Two free crossing fibres collide without friction and without contact
    damping: kinetic + elastic energy is conserved; error against the time
    step (error vs run time).
``strand-fixed``, ``strand-free``
    See :func:`strand_case`.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

__all__ = ["CASES", "twisted_bundle", "capstan_case", "stick_slip_case", "impact_case", "strand_case",
           "costello_strand"]

logger = logging.getLogger(__name__)


def _result(case, error, tolerance, t0, **extra):
    err = float(error)
    return {"case": case, "error": err, "tolerance": float(tolerance), "run_time_s": time.perf_counter() - t0,
            "passed": bool(np.isfinite(err) and err <= tolerance), **extra}


def _chain_elements(n_nodes, offset=0):
    i = np.arange(n_nodes - 1) + offset
    return np.c_[i, i + 1]


def _beam_contact(pairing: str, **kw):
    """The beam-beam contact provider of ``pairing``: ``"nodes"``/``"groups"`` (``BeamContact``)
    or ``"node-chain"`` (``NodeChainContact``)."""
    if pairing == "node-chain":
        from ..node_contact import NodeChainContact

        kw.pop("smoothing_m", None)
        return NodeChainContact(**kw)
    from ..contact import BeamContact

    return BeamContact(pairing=pairing, **kw)


# ------------------------------------------------------------------ capstan
def capstan_case(theta_rad: float, mu: float, *, partner: str = "rigid", elements_per_turn: int = 96,
                 fibre_radius_m: float = 0.2e-6, cylinder_radius_m: float = 1e-3, strain: float = 0.02,
                 n_transits: float | None = None, pairing: str = "nodes", smoothing_m: float | None = None) -> dict:
    """Run one capstan case; returns the measured and exact T2/T1 and the relative error.

    Parameters
    ----------
    theta_rad : wrap angle θ [rad]; mu : friction coefficient.
    partner : ``"rigid"`` (a :class:`~solver.walls.RigidCylinder`) or ``"fibre"``
        (a fixed thick fibre of the cylinder's radius, beam-to-beam contact).
    elements_per_turn : arc discretisation (ln(T2/T1) errs by ~ (2π/n)^2 / 12). 96: with the
        chord-stretch strains the tail's steady sliding at θ = 4π, μ = 0.5 was rougher with 48
        (T2/T1 off by 4.6 % rigid, 2.9 % fibre; 1.5 % and 0.5 % with 96).
    strain : axial strain of the pulled end at slip.
    n_transits : duration of the run in axial wave transits of the fibre (default 100).
    pairing : beam-beam pairing with ``partner="fibre"`` (``"nodes"``, ``"groups"`` or ``"node-chain"``).
    smoothing_m : ``BeamContact`` soft group minimum width [m] (groups; default its default).

    Notes
    -----
    Load T1 is applied at end A (ramped in over 20 % of the run, end B held:
    the fibre slips backwards, T_B/T_A = exp(-μθ), a check too); then end B is
    pulled out at constant speed past slip onset. T2 is the axial force of the
    pulled tail averaged over the last 35 % of the pull (steady sliding), T1 the
    applied load. The rotary inertia is scaled (quasi-static; see the report).
    """
    from solver import BeamSystem, Material, NodalLoad, ReferencePoint, Simulation

    from ..walls import RigidCylinder

    r, Rc = float(fibre_radius_m), float(cylinder_radius_m)
    n_arc = max(2, int(round(theta_rad / (2 * np.pi / elements_per_turn))))
    dphi = theta_rad / n_arc
    if partner == "rigid":
        rho = Rc + r  # nodes on the cylinder (node-to-surface contact)
    else:
        rho = (Rc + r) / math.cos(0.5 * dphi) * (1 + 1e-6)  # chord middles on the cylinder
    pitch = 10 * r / (2 * np.pi)  # axial advance per radian: turns 10 r apart, no self-contact
    phi = np.arange(n_arc + 1) * dphi
    arc = np.c_[rho * np.cos(phi), rho * np.sin(phi), pitch * phi]
    L = float(np.linalg.norm(arc[1] - arc[0]))
    nt = 4
    tA = np.array([0.0, -1.0, 0.0])
    tB = np.array([-math.sin(theta_rad), math.cos(theta_rad), 0.0])
    tailA = arc[0] + np.outer(np.arange(nt, 0, -1) * L, tA)
    tailB = arc[-1] + np.outer(np.arange(1, nt + 1) * L, tB)
    x = np.vstack([tailA, arc, tailB])
    n = len(x)
    el = _chain_elements(n)
    mat = Material.pet()
    radius = np.full(n - 1, r)
    bcs_extra, providers = [], []
    if partner == "fibre":
        zs = np.linspace(-0.2 * Rc, pitch * theta_rad + 0.2 * Rc, 5)
        core = np.c_[np.zeros(5), np.zeros(5), zs]
        x = np.vstack([x, core])
        el = np.vstack([el, _chain_elements(5, n)])
        radius = np.r_[radius, np.full(4, Rc)]
        from solver import FixedNodes

        bcs_extra.append(FixedNodes(np.arange(n, n + 5)))
        providers.append(_beam_contact(pairing, friction=mu, damping_ratio=1.0, smoothing_m=smoothing_m))
    elif partner == "rigid":
        providers.append(RigidCylinder((0, 0, 0), (0, 0, 1), Rc, friction=mu, nodes=np.arange(n), damping_ratio=1.0))
    else:
        from ct2fibre._shared.errors import InputError

        raise InputError(f"partner must be 'rigid' or 'fibre', got {partner!r}")
    system = BeamSystem.from_arrays(x, el, radius, mat, element_fibre=np.r_[np.zeros(n - 1, np.int64),
                                                                           np.ones(len(el) - n + 1, np.int64)])
    EA = mat.E1_Pa * math.pi * r * r
    T2 = strain * EA
    T1 = T2 / math.exp(mu * theta_rad)
    length = L * (n - 1)
    transit = length / mat.wave_speed_m_s
    if n_transits is None:
        n_transits = 100.0
    t_total = n_transits * transit
    t_load = 0.2 * t_total
    t_pull = t_total - t_load
    stretch = strain * Rc * (1 - math.exp(-mu * theta_rad)) / max(mu, 1e-12) + 2 * nt * L * strain
    u_pull = 3.0 * stretch + 0.2 * Rc * theta_rad * strain

    def amp(t):
        s = min(max(t / t_load, 0.0), 1.0)
        return s * s * (3 - 2 * s)

    def ub(t):
        return tB * u_pull * max(t - t_load, 0.0) / t_pull

    bcs = [NodalLoad([0], force_N=T1 * tA, amplitude=amp), ReferencePoint([n - 1], displacement=ub)] + bcs_extra
    sim = Simulation(system, bcs, providers, rotary_inertia_scaling=3e4)
    rec = []

    def cb(s):
        ax = s.element_results()["axial_force_N"]
        rec.append((s.t, ax[1], ax[n - 3]))

    sim.run(t_total, n_records=200, callback=cb)
    t, TA, TB = (np.array(v) for v in zip(*rec))
    back = (t > 0.6 * t_load) & (t <= t_load)
    win = t > t_load + 0.65 * t_pull
    # T1: the applied load (a hanging weight: the measured tail force is noisy at exp(mu theta) ~ 500);
    # T2: steady sliding average. Contact damping ratio 1: with 0.1 the fibre stick-slips at
    # mu theta = 2 pi (the released elastic energy makes it lurch and re-stick, T2/T1 off by 11-35 %);
    # the tangential dashpot is inside the Coulomb cap, so it does not bias the sliding force.
    ratio = float(TB[win].mean() / T1)
    back_ratio = float(TA[back].mean() / TB[back].mean()) if np.any(back) else float("nan")
    exact = math.exp(mu * theta_rad)
    return {"ratio": ratio, "exact": exact, "error": abs(ratio / exact - 1.0),
            "backward_ratio": back_ratio, "backward_error": abs(back_ratio / exact - 1.0),
            "steps": sim.n_steps, "energy_balance_error": sim.energies()["energy_balance_error"]}


def _capstan(partner, quick):
    grid = ([(np.pi, 0.3), (4 * np.pi, 0.1)] if quick else
            [(th, mu) for th in (np.pi / 2, np.pi, 2 * np.pi, 4 * np.pi) for mu in (0.1, 0.3, 0.5)])
    out = []
    # beam-beam contact: every pairing (the scenes use "groups", BeamContact defaults to "nodes")
    for pairing in (("nodes", "groups", "node-chain") if partner == "fibre" else ("nodes",)):
        for th, mu in grid:
            t0 = time.perf_counter()
            r = capstan_case(th, mu, partner=partner, pairing=pairing)
            tag = f" {pairing}" if partner == "fibre" else ""
            out.append(_result(f"capstan-{partner}", r["error"], 0.02, t0, theta_rad=th, mu=mu,
                               note=(f"theta={th / np.pi:.2g}pi mu={mu:.1f}{tag} T2/T1={r['ratio']:.4g} "
                                     f"exact {r['exact']:.4g}"),
                               value=r["ratio"], exact=r["exact"], backward_error=r["backward_error"],
                               steps=r["steps"], energy_balance_error=r["energy_balance_error"],
                               **({"pairing": pairing} if partner == "fibre" else {})))
    return out


# ------------------------------------------------------------------ stick-slip
def stick_slip_case(mu: float = 0.3, *, radius_m: float = 5e-6, normal_force_N: float = 2e-4,
                    duration_s: float = 4e-5, damping_per_s: float = 5e5, pairing: str = "nodes") -> dict:
    """A 3-element fibre on two fixed fibres, pressed by N and pulled along its axis by F = 2 μN t / T.

    Returns the force at slip onset relative to μN, the stick displacement, and
    the friction dissipation against μ N × sliding distance.
    """
    from solver import BeamSystem, FixedNodes, Material, NodalLoad, Simulation


    r = radius_m
    Lf = 60 * r
    top = np.c_[np.linspace(-Lf / 2, Lf / 2, 4), np.zeros(4), np.full(4, 2 * r)]
    a = 10 * r
    sup = [np.c_[np.full(3, xs), np.linspace(-6 * r, 6 * r, 3), np.zeros(3)] for xs in (-a, a)]
    x = np.vstack([top] + sup)
    el = np.vstack([_chain_elements(4), _chain_elements(3, 4), _chain_elements(3, 7)])
    system = BeamSystem.from_arrays(x, el, r, Material.pet(), element_fibre=np.array([0, 0, 0, 1, 1, 2, 2]))
    c = _beam_contact(pairing, friction=mu, damping_ratio=0.3)
    N = normal_force_N
    w = np.array([1, 2, 2, 1]) / 6.0  # lumped weights of a uniform load

    def ramp(t):
        s = min(t / (0.15 * duration_s), 1.0)
        return s * s * (3 - 2 * s)

    def pull(t):
        return max(t - 0.2 * duration_s, 0.0) / (0.8 * duration_s)

    loads = [NodalLoad(np.arange(4), force_N=np.outer(w, [0, 0, -N]), amplitude=ramp),
             NodalLoad(np.arange(4), force_N=np.outer(w, [2 * mu * N, 0, 0]), amplitude=pull)]
    # mass damping (c ~ the lowest bending frequency) calms the vibration the normal load excites;
    # it acts on velocity only, so the onset (at rest) and the friction work are unaffected
    sim = Simulation(system, [FixedNodes(np.arange(4, 10))] + loads, [c], damping_per_s=damping_per_s)
    rec = []

    def cb(s):
        o = c.outputs()
        rec.append((s.t, float(s.x[:4, 0].mean()), float(o["fibre_normal_force_N"][1:].sum()),
                    float(c.energies()["friction_dissipated_J"]),
                    int(o["contact_count"]) > 0 and int(o["sliding_count"]) == int(o["contact_count"])))

    sim.run(duration_s, n_records=400, callback=cb)
    t, xm, fn, ed, sliding = (np.array(v) for v in zip(*rec))
    F = 2 * mu * N * np.array([pull(tt) for tt in t])
    u = xm - xm[0]
    kt = c.tangential_stiffness_N_m
    stick_limit = 2 * mu * N / kt  # two contacts, each stretched up to mu N_i / k_t
    moved = np.flatnonzero(sliding & (t > 0.2 * duration_s))  # all contacts at the Coulomb cap
    f_onset = float(F[moved[0]]) if moved.size else float("inf")
    below = F < 0.9 * mu * N
    stick_u = float(np.max(np.abs(u[below & (t > 0.2 * duration_s)]))) if np.any(below) else 0.0
    # friction work: mu N per unit sliding distance (normal force measured, summed over both contacts)
    du = np.diff(u)
    w_fric = float(np.sum(mu * 0.5 * (fn[1:] + fn[:-1]) * np.abs(du)))
    return {"onset_ratio": f_onset / (mu * N), "stick_displacement_m": stick_u, "stick_limit_m": stick_limit,
            "dissipated_J": float(ed[-1]), "friction_work_J": w_fric,
            "dissipation_error": abs(ed[-1] / w_fric - 1.0) if w_fric > 0 else float("inf"),
            "energy_balance_error": sim.energies()["energy_balance_error"], "steps": sim.n_steps}


def _stick_slip(quick):
    out = []
    for pairing, mu in [(p, mu) for p in ("nodes", "node-chain") for mu in ((0.3,) if quick else (0.1, 0.3, 0.5, 1.0))]:
        t0 = time.perf_counter()
        r = stick_slip_case(mu, pairing=pairing)
        err = max(abs(r["onset_ratio"] - 1.0), r["dissipation_error"])
        tag = " node-chain" if pairing == "node-chain" else ""
        out.append(_result("stick-slip", err, 0.05, t0, mu=mu, onset_ratio=r["onset_ratio"], pairing=pairing,
                           note=(f"mu={mu:.1f}{tag} slip at {r['onset_ratio']:.3f} muN, dissipation/friction work "
                                 f"err {r['dissipation_error']:.2g}"),
                           stick_displacement_m=r["stick_displacement_m"], stick_limit_m=r["stick_limit_m"],
                           dissipated_J=r["dissipated_J"], friction_work_J=r["friction_work_J"],
                           dissipation_error=r["dissipation_error"]))
    return out


# ------------------------------------------------------------------ impact
def impact_case(dt_safety: float = 0.8, *, radius_m: float = 5e-6, speed_m_s: float = 1.0,
                n_elements: int = 10, pairing: str = "nodes") -> dict:
    """Two free crossing fibres collide (no friction, no contact damping); energy drift.

    Fibre A moves at ``speed_m_s`` towards fibre B (at rest, crossing at 90°);
    returns ``|E_end - E_0| / E_0`` with E = kinetic + elastic (beams and
    contact), after the fibres have separated.
    """
    from solver import BeamSystem, Material, Simulation

    r = radius_m
    Lf = 30 * r
    n = n_elements + 1
    s = np.linspace(-Lf / 2, Lf / 2, n) + 0.37 * Lf / n_elements  # crossing between nodes
    a = np.c_[s, np.zeros(n), np.full(n, 2.3 * r)]
    b = np.c_[np.zeros(n), s * 1.1, np.zeros(n)]
    system = BeamSystem.from_arrays(np.vstack([a, b]), np.vstack([_chain_elements(n), _chain_elements(n, n)]),
                                    r, Material.pet())
    c = _beam_contact(pairing, friction=0.0, damping_ratio=0.0)
    sim = Simulation(system, [], [c], dt_safety=dt_safety, energy_tolerance=1.0)
    sim.v[:n, 2] = -speed_m_s
    t_end = 6 * 0.3 * r / speed_m_s + 20 * Lf / Material.pet().wave_speed_m_s
    hist = sim.run(t_end, n_records=20)
    e = sim.energies()
    e0 = 0.5 * float(system.node_mass_kg[:n].sum()) * speed_m_s**2
    e_end = e["kinetic_J"] + e["internal_J"] + e["contact_elastic_J"]
    touched = float(np.max(hist["internal_J"])) > 0
    return {"error": abs(e_end / e0 - 1.0), "steps": sim.n_steps, "dt_s": sim.dt, "touched": touched,
            "separated": e["contact_elastic_J"] == 0.0}


def _impact(quick):
    out = []
    for pairing, sf in [(p, sf) for p in ("nodes", "node-chain") for sf in ((0.8,) if quick else (0.8, 0.4, 0.2, 0.1))]:
        t0 = time.perf_counter()
        r = impact_case(sf, pairing=pairing)
        ok = r["touched"] and r["separated"]
        tag = " node-chain" if pairing == "node-chain" else ""
        out.append(_result("frictionless-impact", r["error"] if ok else float("inf"), 0.01, t0, dt_safety=sf,
                           pairing=pairing, note=f"dt_safety={sf}{tag} energy drift",
                           dt_s=r["dt_s"], steps=r["steps"]))
    return out



# ------------------------------------------------------------------ seven-wire strand
def costello_strand(R1: float, R2: float, alpha_rad: float, E: float, G_mod: float, *, n_wires: int = 6,
                    rotation: str = "fixed") -> dict:
    """Costello's linear theory of a simple straight strand (core + helical wires), per unit strain.

    Thin-rod equations of each helical wire (helix angle α from the strand's
    cross-section plane, helix radius r = R1 + R2): ε = ξ + Δα cot α,
    β r = (ξ - Δr/r) cot α - Δα, changes of curvature and twist Δκ, Δτ of the
    helix, G = E I Δκ, H = G J Δτ, T = E A ξ, N' = H κ - G τ; strand force
    F = E A1 ε + m (T sin α + N' cos α), torque M = G J1 β + m (H sin α + G cos α
    + T r cos α - N' r sin α). The beams have no Poisson contraction, so Δr = 0
    (the wires stay on the rigid core). ``rotation="fixed"``: β = 0;
    ``"free"``: M = 0.

    E, G_mod : Young's and shear modulus of core and wires [Pa].

    Returns ``{"F_per_strain_N", "M_per_strain_Nm", "twist_per_strain_rad_m"}``.
    """
    a = alpha_rad
    r = R1 + R2
    sa, ca = math.sin(a), math.cos(a)
    A2, I2 = math.pi * R2**2, 0.25 * math.pi * R2**4
    A1, J1 = math.pi * R1**2, 0.5 * math.pi * R1**4
    kap0, tau0 = ca * ca / r, sa * ca / r

    def resultants(xi, dal):
        dk = -2 * sa * ca * dal / r
        dt = (ca * ca - sa * sa) * dal / r
        G = E * I2 * dk
        H = G_mod * 2 * I2 * dt
        T = E * A2 * xi
        Np = H * kap0 - G * tau0
        eps = xi + dal * ca / sa
        beta = (xi * ca / sa - dal) / r
        F = E * A1 * eps + n_wires * (T * sa + Np * ca)
        M = G_mod * J1 * beta + n_wires * (H * sa + G * ca + T * r * ca - Np * r * sa)
        return eps, beta, F, M

    # linear in (xi, dal): columns for unit xi and unit dal
    c_xi = np.array(resultants(1.0, 0.0))
    c_da = np.array(resultants(0.0, 1.0))
    if rotation == "fixed":  # eps = 1, beta = 0
        A = np.array([[c_xi[0], c_da[0]], [c_xi[1], c_da[1]]])
    else:  # eps = 1, M = 0
        A = np.array([[c_xi[0], c_da[0]], [c_xi[3], c_da[3]]])
    xi, dal = np.linalg.solve(A, [1.0, 0.0])
    eps, beta, F, M = resultants(xi, dal)
    return {"F_per_strain_N": F, "M_per_strain_Nm": M, "twist_per_strain_rad_m": beta}


def strand_case(rotation: str = "fixed", *, wire_radius_m: float = 5e-6, core_ratio: float = 1.2,
                lay_angle_deg: float = 75.0, n_lays: float = 2.0, elements_per_lay: int = 48,
                strain: float = 2e-3, penalty_scale: float = 30.0, n_transits: float = 60.0,
                pairing: str = "nodes", touch: str | None = None) -> dict:
    """Seven-wire strand (straight core, six helical wires) in tension; axial stiffness and torque.

    Ends coupled to reference points: one fixed, the other pulled along the
    axis quasi-statically (dynamic relaxation), rotation ``"fixed"``
    (restricted) or ``"free"``. Compared with :func:`costello_strand` (ν = 0:
    the beams have no Poisson contraction): ``"fixed"`` — axial force and
    torque per strain; ``"free"`` — axial force and end rotation per strain.
    Frictionless contact between wires and core (penalty x ``penalty_scale``
    keeps the radial contact compliance small). ``pairing``: the beam-beam contact; ``touch``:
    where the wires touch the core at the start, ``"chords"`` (chord middles; the default of the
    pair contact, which looks there) or ``"nodes"`` (the default of ``"node-chain"``, which looks
    at the nodes: with chord middles touching, its nodes start a sagitta, ``r (1 / cos(Δφ/2) - 1)``,
    off the core and the strand is too soft, 20 % at 24 elements per lay).
    """
    from solver import BeamSystem, Material, ReferencePoint, Simulation, SmoothRamp

    R2 = wire_radius_m
    R1 = core_ratio * R2
    alpha = math.radians(lay_angle_deg)
    r = R1 + R2
    lay = 2 * math.pi * r * math.tan(alpha)  # axial length of one turn
    length = n_lays * lay
    n_el = int(round(n_lays * elements_per_lay))
    dphi = 2 * math.pi * n_lays / n_el
    # the wires touch the core where the contact looks (``touch``, default by pairing): at the chord
    # middles for the pair contact, at the nodes for the node-chain contact
    touch = touch or ("nodes" if pairing == "node-chain" else "chords")
    if touch not in ("nodes", "chords"):
        from ct2fibre._shared.errors import InputError

        raise InputError(f"touch must be 'nodes' or 'chords', got {touch!r}")
    r_nodes = r * (1 + 1e-6) / (1.0 if touch == "nodes" else math.cos(0.5 * dphi))
    z = np.linspace(0.0, length, n_el + 1)
    nodes = [np.c_[np.zeros(n_el + 1), np.zeros(n_el + 1), z]]
    for k in range(6):
        ph = 2 * math.pi * k / 6 + 2 * math.pi * z / lay
        nodes.append(np.c_[r_nodes * np.cos(ph), r_nodes * np.sin(ph), z])
    x = np.vstack(nodes)
    nn = n_el + 1
    el = np.vstack([_chain_elements(nn, k * nn) for k in range(7)])
    radius = np.r_[np.full(n_el, R1), np.full(6 * n_el, R2)]
    mat = Material.pet()
    system = BeamSystem.from_arrays(x, el, radius, mat, element_fibre=np.repeat(np.arange(7), n_el))
    bottom = np.arange(7) * nn
    top = bottom + nn - 1
    wave = length / mat.wave_speed_m_s
    t_load = n_transits * wave
    rp_top = ReferencePoint(top, "restricted" if rotation == "fixed" else "free",
                            displacement=SmoothRamp((0.0, 0.0, strain * length), t_load))
    rp_bot = ReferencePoint(bottom, fixed=True)
    c = _beam_contact(pairing, friction=0.0, penalty_scale=penalty_scale, damping_ratio=0.3)
    sim = Simulation(system, [rp_bot, rp_top], [c], quasi_static=True, rotary_inertia_scaling=10.0,
                     max_kinetic_ratio=1.0)
    sim.run(1.5 * t_load)
    F, M = sim.reaction(rp_top)
    q = sim.rp_rotation(rp_top)
    rot_z = 2 * math.atan2(q[3], q[0])
    eps = strain
    ref = costello_strand(R1, R2, alpha, mat.E1_Pa, mat.G12_Pa, rotation=rotation)
    out = {"F_per_strain_N": float(F[2]) / eps, "M_per_strain_Nm": float(M[2]) / eps,
           "twist_per_strain_rad_m": rot_z / length / eps, "steps": sim.n_steps,
           "contacts": int(c.outputs()["contact_count"])}
    out["ref"] = ref
    out["error_F"] = abs(out["F_per_strain_N"] / ref["F_per_strain_N"] - 1)
    if rotation == "fixed":
        out["error_2"] = abs(abs(out["M_per_strain_Nm"]) / abs(ref["M_per_strain_Nm"]) - 1)
    else:
        out["error_2"] = abs(abs(out["twist_per_strain_rad_m"]) / abs(ref["twist_per_strain_rad_m"]) - 1)
    return out


def _strand(rotation, quick):
    kw = (dict(n_lays=1.0, elements_per_lay=24, penalty_scale=10.0, n_transits=30.0 if rotation == "fixed" else 120.0)
          if quick else {})
    second = "torque" if rotation == "fixed" else "end rotation"
    out = []
    for pairing in ("nodes", "node-chain"):
        t0 = time.perf_counter()
        r = strand_case(rotation, pairing=pairing, **kw)
        err = max(r["error_F"], r["error_2"])
        tag = "node-chain: " if pairing == "node-chain" else ""
        out.append(_result(
            f"strand-{rotation}", err, 0.10 if quick else 0.05, t0, quick=quick, pairing=pairing,
            note=f"{tag}axial stiffness err {r['error_F']:.2g}, {second} err {r['error_2']:.2g} (Costello)",
            n_elements=7 * (24 if quick else int(round(2 * 48))), error_axial_stiffness=r["error_F"],
            **{f"error_{second.replace(' ', '_')}": r["error_2"]},
            F_per_strain_N=r["F_per_strain_N"], costello_F_per_strain_N=r["ref"]["F_per_strain_N"],
            M_per_strain_Nm=r["M_per_strain_Nm"], costello_M_per_strain_Nm=r["ref"]["M_per_strain_Nm"],
            twist_per_strain_rad_m=r["twist_per_strain_rad_m"],
            costello_twist_per_strain_rad_m=r["ref"]["twist_per_strain_rad_m"], steps=r["steps"]))
    return out


def _hex_points(n: int, spacing: float) -> np.ndarray:
    """The ``n`` points of a hexagonal lattice closest to the origin (ties by angle), (n, 2)."""
    k = int(np.ceil(np.sqrt(n))) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    p = np.c_[(i + 0.5 * j).ravel(), (j * np.sqrt(3) / 2).ravel()] * spacing
    r = np.round(np.hypot(p[:, 0], p[:, 1]) / spacing, 9)
    a = np.arctan2(p[:, 1], p[:, 0])
    order = np.lexsort((a, r))
    return p[order[:n]]


def twisted_bundle(n_fibres: int, n_elements: int, *, radius_m: float = 5e-6,
                   element_length_m: float | None = None, surface_angle_deg: float = 20.0,
                   compaction: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A hexagonally packed bundle of straight fibres twisted into helices.

    Parameters
    ----------
    n_fibres, n_elements : fibres and elements per fibre.
    radius_m : fibre radius [m].
    element_length_m : axial element length [m]; default 3 radii (the study's 15 μm seed).
    surface_angle_deg : helix angle of the outermost fibres to the bundle axis (z).
    compaction : lattice spacing / (2 radius); < 1 overcloses neighbours.

    Returns
    -------
    nodes_m : (n_fibres * (n_elements + 1), 3) float64
    elements : (n_fibres * n_elements, 2) int64
    element_fibre : (n_fibres * n_elements,) int64
    """
    L = 3.0 * radius_m if element_length_m is None else element_length_m
    xy = _hex_points(n_fibres, 2.0 * radius_m * compaction)
    rho = np.hypot(xy[:, 0], xy[:, 1])
    phi0 = np.arctan2(xy[:, 1], xy[:, 0])
    rmax = max(rho.max(), radius_m)
    pitch = 2 * np.pi * rmax / np.tan(np.radians(surface_angle_deg)) if surface_angle_deg > 0 else np.inf
    z = np.arange(n_elements + 1) * L
    th = 2 * np.pi * z / pitch
    nodes = np.empty((n_fibres, n_elements + 1, 3))
    nodes[:, :, 0] = rho[:, None] * np.cos(phi0[:, None] + th[None, :])
    nodes[:, :, 1] = rho[:, None] * np.sin(phi0[:, None] + th[None, :])
    nodes[:, :, 2] = z[None, :]
    base = (np.arange(n_fibres) * (n_elements + 1))[:, None]
    e0 = (base + np.arange(n_elements)[None, :]).ravel()
    elements = np.c_[e0, e0 + 1].astype(np.int64)
    fibre = np.repeat(np.arange(n_fibres, dtype=np.int64), n_elements)
    return nodes.reshape(-1, 3), elements, fibre


CASES = {
    "capstan-rigid": lambda quick: _capstan("rigid", quick),
    "capstan-fibre": lambda quick: _capstan("fibre", quick),
    "stick-slip": _stick_slip,
    "frictionless-impact": _impact,
    "strand-fixed": lambda quick: _strand("fixed", quick),
    "strand-free": lambda quick: _strand("free", quick),
}
