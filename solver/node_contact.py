"""Node-to-chain contact: each node against the nearest point of each partner fibre chain.

:class:`NodeChainContact` is a ``ForceProvider`` like :class:`solver.contact.BeamContact` and
shares its broad phase (the Verlet list of element pairs, partial rebuilds, the affine skin test).
Its narrow phase evaluates *entries* instead of element pairs: one per node and partner chain
proposed by the candidate pairs (in a dense yarn about one entry per candidate pair's node,
against the 9 candidate pairs per element of the pair contact).

Model
-----
* Gap of an entry (node ``a``, chain ``B``): distance from the node to the polyline of ``B``
  minus both contact radii, at the nearest point found by walking along ``B`` from the entry's
  tracked element (kept across steps and rebuilds). The distance to a polyline is continuous,
  so the potential ``sum (w kn / 2) min(g, 0)^2`` is continuous and its gradient (the force) is
  exact: the nearest point's motion does no work. No contact switches on or off at a finite
  depth where the nearest point passes a node or a kink.
* Sides, between similar chains ``A`` and ``B`` (contact sizes within 2x,
  :func:`solver.contact.group_side_weights`):

  - ``sides="one"``: only the nodes of the finer chain against the other, with weight 1 (the
    smaller contact size of :func:`solver.contact.chain_contact_sizes`; on a tie the lower
    fibre id);
  - ``sides="both"``: the nodes of ``A`` against ``B`` and those of ``B`` against ``A``, 1/2
    each: twice the entries for the same stiffness per unit length (the only choice before
    2026-12-25);
  - ``sides="auto"`` (the default): one side where the nodes sample the first list's element
    pairs closely, else both (also where the first list is empty). The test is the sampling error of the limitation below, relative to
    the radii: its 99th percentile must be at most ``_AUTO_ONE_SIDE_SAMPLING`` = 0.02. The
    ring-spun yarn has 0.002-0.007 (2.7° median angle). A 7-fibre helical bundle at 34-50
    turns/cm with 25 μm elements has 0.08-0.19: its ring crosses the core at 12-18°.

  Against a much coarser chain the fine side runs alone, and a chain against its own distant
  parts from both sides, 1/2 each, whatever ``sides`` says. One side loses the contacts that only
  the other side's nodes find. On that bundle the ring's chord middles press into the straight
  core between the ring's nodes, and from one side the core's staple pieces carried no load.
  3 mm ring-spun yarn, 100 mm/min to 30 %: one side had 173,870 entries at 15 % strain
  against 347,607 and took 2.06 against 3.83 min CPU (1.11 against 2.14 min wall). The force at
  30 % was 36.592 against 36.596 N, the energy error 2.9e-5 against 2.4e-5 (docs/solver.md,
  "One side of each pair of fibres").
* Weights: the side weight times the node's share of the median element length (half the
  lengths of its elements over the median length): the same stiffness per unit length as the
  group pairing, with a fibre end carrying half a node's.
* Step: each node's own, ``sqrt(m / (8 w k))`` (:meth:`NodeChainContact.stable_dt`; ``w`` the
  weight both sides would have, which one side's entries carry between them): a fibre end (half
  the stiffness, half the mass) does not shorten it. With the default penalty the
  weight also carries ``(min(r_A, r_B) / r_median)^2`` between chains A and B (the penalty
  ``0.25 E1 π r² / L`` of the thinner fibre), so a thin fibre's lighter nodes get a softer
  spring and do not shorten it either (the ring-spun yarn, radii 4.25-5.75 μm, 3 mm: the
  contact's step rose from 0.91 to 1.07 of the beams'); an explicit ``stiffness_N_m`` is the
  same for all.
* Normal penalty and damping, the Coulomb stick spring per entry (carried while the entry
  stays in the list) and the energy bookkeeping are those of :class:`BeamContact`; the
  friction acts between the node and the nearest point.
* Limitation: the nodes sample each fibre at the element length. Where two chains cross at
  an angle θ between nodes, the contact is found late by up to about
  ``(r_a + r_b) - sqrt((r_a + r_b)^2 - (L/2)^2 sin^2 θ)``: nothing for the near-parallel
  fibres of a yarn (0.09 μm at 10° for 5 μm fibres and 15 μm elements), 3.4 μm at 90°. Use
  elements shorter than the fibre diameter where fibres cross steeply (or the pair contact).
* Initial overclosures: ``"report"`` and ``"keep"`` as in :class:`BeamContact`; ``"ramp"`` is
  not offered.
* Memory order: the contact works on its own copy of the model's nodes and elements, ordered in
  slabs of ``_ORDER_SLAB_ELEMENTS`` median elements along the model's longest axis (model order
  within a slab). A node's partners then lie near it in memory: a fibre-by-fibre order puts the
  partner chains of each node a whole fibre apart. Positions and velocities are gathered into
  that order each step and the forces are added in the model's; outputs, ``pairs`` and
  checkpoints are in the model's order (:func:`_slab_order`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ._kernels import contact as _k
from ._kernels import contact_node as _kn
from .contact import BeamContact, _input_error, _scatter_cuts, chain_contact_sizes, damped_step_factor

__all__ = ["NodeChainContact"]

#: slabs of the contact's memory order span this many median elements along the model's longest axis
_ORDER_SLAB_ELEMENTS = 8


def _slab_order(x0: np.ndarray, elements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The contact's memory order: ``(perm_n, perm_e)``, the model's node and element of each
    internal one (nodes by slab of ``_ORDER_SLAB_ELEMENTS`` median element lengths along the
    longest axis of ``x0`` [m], elements by the slab of their first node; the model's order
    within a slab).

    In a yarn (fibres numbered one after another) each node's partner chains are whole fibres
    apart in the model's order; in slabs they are within the slab's few hundred kB. 3 mm ring-spun
    yarn at 15 % strain, serial entry forces, one state, interleaved: 23.8 -> 20.5 ms (best of 15).
    """
    n, e = x0.shape[0], elements.shape[0]
    if n == 0 or e == 0:
        return np.arange(n), np.arange(e)
    lo = x0.min(axis=0)
    ax = int(np.argmax(x0.max(axis=0) - lo))
    length = np.linalg.norm(x0[elements[:, 1]] - x0[elements[:, 0]], axis=1)
    pos = length[length > 0]
    h = _ORDER_SLAB_ELEMENTS * (float(np.median(pos)) if pos.size else 1.0)
    slab = np.floor((x0[:, ax] - lo[ax]) / h).astype(np.int64) if h > 0 else np.zeros(n, np.int64)
    return np.argsort(slab, kind="stable"), np.argsort(slab[elements[:, 0]], kind="stable")


def _inverse(perm: np.ndarray) -> np.ndarray:
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.shape[0])
    return inv


def _renumbered_pairs(pairs: np.ndarray, el_map: np.ndarray) -> np.ndarray:
    """Element pairs (P, 2) in the numbers ``el_map`` gives, each row ascending, rows sorted."""
    p = np.sort(el_map[pairs], axis=1)
    return np.ascontiguousarray(p[np.lexsort((p[:, 1], p[:, 0]))])


def _renumbered_entries(ent: dict, node_map: np.ndarray, chain_map: np.ndarray, el_map: np.ndarray) -> dict:
    """The entry arrays ``ent`` (``_STATE_KEYS``) with nodes, chains and tracked elements in the
    numbers the maps give, sorted by node, then chain (copies)."""
    ent = dict(ent, e_node=node_map[ent["e_node"]], e_chain=chain_map[ent["e_chain"]], e_seg=el_map[ent["e_seg"]])
    order = np.lexsort((ent["e_chain"], ent["e_node"]))
    return {key: np.ascontiguousarray(val[order]) for key, val in ent.items()}

#: ``sides=`` choices of :class:`NodeChainContact`
_SIDES = ("auto", "one", "both")

#: ``sides="auto"`` runs one side where the 99th percentile over the first list's element pairs of
#: the nodes' sampling error at the pair's angle, relative to the sum of the radii, is at most this
_AUTO_ONE_SIDE_SAMPLING = 0.02


def _sampling_error(x: np.ndarray, elements: np.ndarray, radius_m: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Per element pair, how late the nodes of one element find a crossing with the other,
    relative to the sum of the radii: ``1 - sqrt(1 - ((L/2) sin θ / (r_a + r_b))^2)`` with ``θ``
    the angle of the elements at ``x`` [m] and ``L`` the longer one's length (1 where the
    crossing falls between the nodes altogether)."""
    if pairs.shape[0] == 0:
        return np.zeros(0)
    d = x[elements[:, 1]] - x[elements[:, 0]]
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-300)[:, None]
    a, b = pairs[:, 0], pairs[:, 1]
    sin2 = np.clip(1.0 - np.einsum("ij,ij->i", u[a], u[b]) ** 2, 0.0, 1.0)
    q = (0.5 * np.maximum(length[a], length[b])) ** 2 * sin2 / np.maximum(radius_m[a] + radius_m[b], 1e-300) ** 2
    return 1.0 - np.sqrt(np.clip(1.0 - q, 0.0, 1.0))


def _one_side(side_w: np.ndarray, size_m: np.ndarray, fibre: np.ndarray) -> np.ndarray:
    """Side weights with each pair of similar chains (weight 1/2 from both sides) seen from one
    side only, weight 1: the chain of smaller contact size ``size_m`` [m], on a tie that of the
    lower fibre id ``fibre`` (per chain; then the lower chain number). The diagonal (a chain
    against its own distant parts) and the fine-against-coarse weights (1 and 0) are kept."""
    c = np.arange(side_w.shape[0])
    rank = np.empty_like(c)
    rank[np.lexsort((c, fibre, size_m))] = c
    shared = (side_w == 0.5) & (c[:, None] != c[None, :])
    return np.where(shared, np.where(rank[:, None] < rank[None, :], 1.0, 0.0), side_w)


#: per-element arrays of the broad phase carried by a checkpoint (in the model's element order)
_ELEMENT_STATE_KEYS = ("credit", "skin_el", "rate")

#: entry arrays carried by a checkpoint (beside the broad phase's pair list)
_STATE_KEYS = ("e_node", "e_chain", "e_seg", "e_g0", "e_w", "ut", "slip", "off", "e_fn", "e_fd", "e_ft",
               "e_n", "e_t", "e_live")


class NodeChainContact(BeamContact):
    """Beam-to-beam contact, node against partner chain, with Coulomb friction.

    Parameters
    ----------
    As :class:`solver.contact.BeamContact`, except ``pairing`` (fixed: ``"node-chain"``),
    ``smoothing_m`` (no minimum over pairs to smooth) and ``overclosure="ramp"`` (not offered), and:

    sides : {"auto", "one", "both"}, default "auto"
        Between similar chains, the nodes of the finer one only against the other, with weight 1
        (``"one"``), or the nodes of each against the other, 1/2 each (``"both"``; twice the
        entries). ``"auto"``: one side where the fibres lie nearly parallel to their partners,
        else both (decided at the first pair list; :attr:`sides_used`). See the module docstring.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> x0 = np.array([[0, 0, 0], [1, 0, 0], [0, 0, .9], [1, 0, .9]]) * 1e-5  # parallel, 1 um overlap
    >>> sys = SimpleNamespace(x0=x0, elements=np.array([[0, 1], [2, 3]]), radius_m=5e-6,
    ...                       element_fibre=None, material=SimpleNamespace(E1_Pa=7e9))
    >>> c = NodeChainContact(friction=0.3)
    >>> c.prepare(sys, np.full(4, 1e-9))
    >>> c.initial_overclosures["count"], c.sides_used  # (parallel chains: the first chain's nodes)
    (2, 'one')
    >>> f = np.zeros((4, 3)); c.add_forces(0.0, 1e-9, x0, np.zeros((4, 3)), f, np.zeros((4, 3)))
    >>> bool(f[2:, 2].sum() > 0 and np.allclose(f.sum(axis=0), 0))
    True
    """

    def __init__(self, friction: float = 0.3, *, overclosure: str = "report", sides: str = "auto", **kw) -> None:
        if sides not in _SIDES:
            raise _input_error(f'sides must be one of {", ".join(map(repr, _SIDES))}, got {sides!r}')
        self.sides = sides
        self._sides_used = None if sides == "auto" else sides
        if overclosure == "ramp":
            raise _input_error('overclosure="ramp" is not offered with the node-chain contact; '
                               'use "keep" (stress-free) or "report", or pairing="groups"')
        for key in ("pairing", "smoothing_m"):
            if kw.pop(key, None) not in (None, "node-chain"):
                raise _input_error(f"NodeChainContact takes no {key}= (it is the node-chain pairing)")
        super().__init__(friction, overclosure=overclosure, pairing="nodes", **kw)
        self.pairing = "node-chain"

    # ------------------------------------------------------------------ set-up
    def prepare(self, system, node_mass_kg: np.ndarray) -> None:
        """Set up in the contact's memory order (:func:`_slab_order`), then as
        :meth:`BeamContact.prepare`."""
        from types import SimpleNamespace

        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        x0 = np.asarray(getattr(system, "x0"), np.float64)
        el = np.asarray(getattr(system, "elements"))
        m = np.asarray(node_mass_kg, np.float64)
        ok = (x0.ndim == 2 and x0.shape[1:] == (3,) and el.ndim == 2 and el.shape[1:] == (2,)
              and m.shape == (x0.shape[0],) and np.issubdtype(el.dtype, np.integer)
              and (el.size == 0 or (el.min() >= 0 and el.max() < x0.shape[0])))
        if not ok:  # (BeamContact.prepare says what is wrong; should it take them, the model's order)
            super().prepare(system, node_mass_kg)
            self._perm_n = self._inv_n = np.arange(self._m.shape[0])
            self._perm_e = self._inv_e = np.arange(self._el.shape[0])
            self._chain_to_model = self._chain_from_model = np.arange(self._n_chain)
            return
        el = el.astype(np.int64)
        n, e = x0.shape[0], el.shape[0]
        pn, pe = _slab_order(x0, el)
        self._perm_n, self._perm_e = pn, pe
        self._inv_n, self._inv_e = _inverse(pn), _inverse(pe)
        # the model's chain labels (system_arrays: connected components of the model's element
        # graph), kept for the checkpoints and, without element_fibre, as the fibre ids
        g = coo_matrix((np.ones(2 * e), (np.r_[el[:, 0], el[:, 1]], np.r_[el[:, 1], el[:, 0]])), shape=(n, n))
        label = connected_components(g.tocsr(), directed=False)[1]
        chain_model = np.asarray(label[el[:, 0]], np.int64)
        r = np.broadcast_to(np.asarray(getattr(system, "radius_m"), np.float64), (e,))
        rest = getattr(system, "rest_length_m", None)
        fib = getattr(system, "element_fibre", None)
        view = SimpleNamespace(
            x0=np.ascontiguousarray(x0[pn]), elements=np.ascontiguousarray(self._inv_n[el[pe]]),
            radius_m=np.ascontiguousarray(r[pe]),
            rest_length_m=None if rest is None else np.ascontiguousarray(np.asarray(rest, np.float64)[pe]),
            element_fibre=np.ascontiguousarray((chain_model if fib is None else np.asarray(fib))[pe]),
            material=getattr(system, "material", None))
        super().prepare(view, np.ascontiguousarray(m[pn]))
        self._chain_to_model = np.zeros(self._n_chain, np.int64)
        self._chain_to_model[self._chain] = chain_model[pe]
        self._chain_from_model = np.zeros(int(label.max()) + 1 if n else 1, np.int64)
        used = np.unique(self._chain)
        self._chain_from_model[self._chain_to_model[used]] = used

    def _prepare_arrays(self, a: dict) -> None:
        el = self._el
        n = a["x0"].shape[0]
        e = el.shape[0]
        self._node_chain = np.full(n, -1, np.int64)
        self._node_chain[el[:, 0]] = self._chain
        self._node_chain[el[:, 1]] = self._chain
        self._node_s = np.ascontiguousarray(a["s_node"], np.float64)
        self._chain_r = np.zeros(self._n_chain)
        self._chain_r[self._chain] = self._r  # (one contact radius per chain: contact_radius="fibre")
        if self.contact_radius != "fibre":
            raise _input_error('the node-chain contact needs contact_radius="fibre" (one radius per chain)')
        if self.sides == "auto":  # (decided again for each model prepared)
            self._sides_used = None
        # both sides' weights (also the step's: one side's entries carry both halves, ``stable_dt``)
        # and one side's; ``_side_weight`` is the one that runs (``sides="auto"``: decided at the
        # first list, ``_install``)
        fibre = np.zeros(self._n_chain, np.int64)
        fibre[self._chain] = self._fibre
        w_one = _one_side(self._side_weight, chain_contact_sizes(a["length"], self._r, self._chain, self._n_chain),
                          fibre)
        w_both = self._side_weight
        if self._k_user is None and self._r.size:
            # the default penalty per fibre size: times (min(r_A, r_B) / r_median)^2 between chains
            # A and B, so a node's stiffness scales as its mass and the thinnest fibre does not set
            # the step (``stable_dt``); the same penalty where all fibres have one radius
            r_med = float(np.median(a["radius"]))
            rc = self._chain_r
            scale = (np.minimum(rc[:, None], rc[None, :]) / r_med) ** 2
            w_one, w_both = w_one * scale, w_both * scale
        self._weights = {"one": w_one, "both": w_both}
        self._side_weight = self._weights[self._sides_used or "both"]
        # the element across each end node, in the same chain (-1: a chain end or a branch)
        ent_node = el.ravel()
        order = np.argsort(ent_node, kind="stable")
        sn = ent_node[order]
        first = np.searchsorted(sn, sn, side="left")
        last = np.searchsorted(sn, sn, side="right")
        two = (last - first) == 2
        mate = np.where(np.arange(2 * e) == first, first + 1, first)
        other = np.full(2 * e, -1, np.int64)
        other[order[two]] = order[mate[two]] // 2
        self._nb_el = np.ascontiguousarray(other.reshape(e, 2))
        # the (at most two) elements of each node, -1 where none
        self._node_el = np.full((n, 2), -1, np.int64)
        rank = np.arange(2 * e) - first  # (the stable sort keeps a node's elements ascending)
        sel = rank < 2
        self._node_el[sn[sel], rank[sel]] = order[sel] // 2
        length = a["length"] if a.get("rest_length") is None else a["rest_length"]
        self._node_len = np.zeros(n)
        np.add.at(self._node_len, el[:, 0], 0.5 * length)
        np.add.at(self._node_len, el[:, 1], 0.5 * length)
        pos = length[length > 0]
        self._l_med = float(np.median(pos)) if pos.size else 1.0
        self._rho = np.zeros(self._n_chain)
        self._n_ent = 0
        for key in _STATE_KEYS:
            setattr(self, "_" + key, None)

    def _alloc(self, p: int, history_fill: bool = True) -> None:
        """Only the broad phase's pair arrays (the entries are allocated by ``_install``)."""
        self._g_ref = np.zeros(p)
        self.n_active = 0

    def _install(self, new: np.ndarray, g_ref: np.ndarray, x: np.ndarray) -> None:
        """Make ``new`` (gaps ``g_ref`` at ``x``) the pair list and rebuild the entries from it,
        carrying the tracked elements and friction history over."""
        self._pairs = new
        self._g_ref = g_ref
        if self._sides_used is None:  # sides="auto", the first list
            err = _sampling_error(x, self._el, self._r, new)
            p99 = float(np.percentile(err, 99)) if err.size else math.inf  # (no pairs yet: both)
            self._use_sides("one" if p99 <= _AUTO_ONE_SIDE_SAMPLING else "both")
            from .contact import logger

            logger.info('node-chain contact, sides = "auto": %s (99th percentile of the nodes\' sampling error '
                        'over the first list\'s %d element pairs: %.3g of the radii, one side up to %g)',
                        self._sides_used, err.size, p99, _AUTO_ONE_SIDE_SAMPLING)
        node, chain, seed, g0 = _kn._build_entries(new, g_ref, self._el, self._chain, self._side_weight,
                                                   self._node_el)
        ut, slip, off, live = self._entry_pools(node.shape[0])
        seg = seed
        if self._e_node is not None:
            _kn._transfer_entries(self._e_node, self._e_chain, self._e_seg, self._ut, self._slip, self._off,
                                  node, chain, seg, ut, slip, off, live)
        else:
            ut.fill(0.0)
            slip.fill(False)
            off.fill(0.0)
            live.fill(0)
        w = self._side_weight[self._node_chain[node], chain] * (self._node_len[node] / self._l_med)
        self._adopt(node, chain, seg, g0, w, ut, slip, off, live, x)

    def _use_sides(self, sides: str) -> None:
        self._sides_used = sides
        self._side_weight = self._weights[sides]

    @property
    def sides_used(self) -> str | None:
        """The sides that run, ``"one"`` or ``"both"`` (``sides="auto"``: None before :meth:`prepare`)."""
        return self._sides_used

    def _partial_rebuild(self, x: np.ndarray, hot: np.ndarray) -> None:
        """Search again from the ``hot`` elements only, as :meth:`BeamContact._partial_rebuild`,
        and rebuild only the entries of the nodes whose elements' pairs changed.

        Cost O(hot) in searches, closest points and entries built, plus a few light passes over
        the pair list and the entries: the kept pairs' gaps are not computed again (only the
        entries use them), and the kept entries' gap bounds move to the new build by the skin
        test's map. Only the nodes of elements whose pairs changed (a pair left or joined) get
        their entries built again. The entries, their order and their history are those of a
        rebuild from the merged list (tested); only the kept entries' bounds are lower.
        """
        new_p, new_g = self._search(_k._hot_pairs_gaps, x, hot)  # (marks oversize hot)
        pairs, changed, _ = _k._merge_pairs(self._pairs, hot, new_p)
        node_aff, touch = _kn._affected_nodes(changed, self._el, self._node_el)
        sub = _kn._pairs_touching(pairs, touch)
        g_sub = np.empty(sub.shape[0])
        _k._pair_gaps(x, self._el, self._r, sub, g_sub)
        s_node, s_chain, s_seed, s_g0 = _kn._build_entries(sub, g_sub, self._el, self._chain, self._side_weight,
                                                           self._node_el)
        q = int(np.count_nonzero(~node_aff[self._e_node])) + int(np.count_nonzero(node_aff[s_node]))
        _kn._chain_rho(self._disp_el, self._chain, self._rho)  # (this step's map: the skin test's)
        node, chain, seg = (np.empty(q, np.int64) for _ in range(3))
        g0, w = np.empty(q), np.empty(q)
        ut, slip, off, live = self._entry_pools(q)
        _kn._splice_entries(self._e_node, self._e_chain, self._e_seg, self._e_g0, self._e_w, self._ut, self._slip,
                            self._off, s_node, s_chain, s_seed, s_g0, node_aff, self._node_chain, self._chain_r,
                            self._node_disp, self._rho, self._sigma, self._side_weight, self._node_len,
                            self._l_med, node, chain, seg, g0, w, ut, slip, off, live)
        self._partial_credits(hot)
        self._pairs = pairs
        self._g_ref = np.zeros(0)  # (the kept pairs' gaps are not kept: only the entries use them)
        self._adopt(node, chain, seg, g0, w, ut, slip, off, live, x)

    def _entry_pools(self, q: int) -> tuple[np.ndarray, ...]:
        """Pooled friction-history arrays for ``q`` entries (not those of the current list)."""
        self._flip = 1 - getattr(self, "_flip", 0)
        h = str(self._flip)
        return (self._pooled("ut" + h, (q, 3), np.float64, None), self._pooled("slip" + h, (q,), np.bool_, None),
                self._pooled("off" + h, (q,), np.float64, None), self._pooled("e_live", (q,), np.uint8, None))

    def _adopt(self, node, chain, seg, g0, w, ut, slip, off, live, x: np.ndarray) -> None:
        """Make these the entries (their forces 0: the last step's second half of work is booked)
        with the build at ``x``."""
        q = node.shape[0]
        self._e_node, self._e_chain, self._e_seg, self._e_g0, self._e_w = node, chain, seg, g0, w
        self._ut, self._slip, self._off, self._e_live = ut, slip, off, live
        self._e_fn = self._pooled("e_fn", (q,), np.float64, 0.0)
        self._e_fd = self._pooled("e_fd", (q,), np.float64, 0.0)
        self._e_ft = self._pooled("e_ft", (q, 3), np.float64, 0.0)
        self._e_n = self._pooled("e_n", (q, 3), np.float64, 0.0)
        self._e_t = self._pooled("e_t", (q,), np.float64, 0.0)
        self._e_gap = self._pooled("e_gap", (q,), np.float64, np.nan)
        self._scatter_cuts = _scatter_cuts(q)
        self._n_ent = q
        self._x_ref[:] = x
        self._set_reference()
        self._disp_el[:] = 0.0
        self._node_disp[:] = 0.0
        self._sigma = 1.0
        self.n_rebuilds += 1

    def _evaluate(self, x: np.ndarray, v: np.ndarray, kn: float, kt: float, zeta: float, mu_s: float,
                  mu_k: float, dt: float, parallel: bool) -> tuple[float, float, float]:
        _kn._chain_rho(self._disp_el, self._chain, self._rho)
        return (_kn._entry_forces_par if parallel else _kn._entry_forces)(
            x, v, self._el, self._nb_el, self._m, self._node_chain, self._node_s, self._chain_r, self._s_lo,
            self._s_hi, self.exclusion_radii, self._e_node, self._e_chain, self._e_seg, self._e_g0, self._e_w,
            self._ut, self._slip, self._off, kn, kt, zeta, mu_s, mu_k, dt,
            self._e_fn, self._e_fd, self._e_ft, self._e_n, self._e_t, self._e_gap, self._e_live,
            self._node_disp, self._rho, self._sigma)

    def _initial_overclosures(self, x0: np.ndarray) -> None:
        x0 = np.ascontiguousarray(x0, np.float64)
        self._node_disp[:] = 0.0
        self._disp_el[:] = 0.0
        e_unit = self._evaluate(x0, np.zeros_like(x0), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)[0]
        over = self._e_fn > 0
        gap = self._e_gap.copy()
        self._e_fn[:] = 0.0
        self._e_fd[:] = 0.0
        self._e_live[:] = 0
        self.initial_overclosures = {"count": int(over.sum()),
                                     "max_depth_m": float(-gap[over].min()) if over.any() else 0.0}
        if over.any():
            from .contact import logger

            logger.warning("%d initial contact overclosure(s) (node, partner fibre), deepest %.3g m (%s)",
                           over.sum(), self.initial_overclosures["max_depth_m"],
                           "kept stress-free" if self.overclosure == "keep" else "pushed apart from t = 0")
            if self.overclosure == "keep":
                self._off[over] = gap[over]
            else:
                self._e_el = self.stiffness_N_m * e_unit

    # ------------------------------------------------------------------ protocol
    def _pending_work(self, v: np.ndarray, dt: float) -> tuple[float, float]:
        return _kn._pending_work_entries(self._el, self._e_node, self._e_seg, v, self._e_fd, self._e_ft,
                                         self._e_n, self._e_t, dt)

    def add_forces(self, t: float, dt: float, x: np.ndarray, v: np.ndarray, f: np.ndarray,
                   m: np.ndarray) -> None:
        """Add contact forces [N] at time ``t`` [s] to ``f`` (N, 3) in place (no nodal moments)."""
        t0 = time.perf_counter()
        x, v = self._internal(x, "x"), self._internal(v, "v")
        e_d, e_f = self._skin_test(x, v, float(dt))
        t1 = time.perf_counter()
        e_el, d1, f1 = self._evaluate(x, v, self.stiffness_N_m, self.tangential_stiffness_N_m,
                                      self.damping_ratio, self.friction_static, self.friction, float(dt),
                                      self._par)
        self._e_el = e_el
        self._e_damp += e_d + d1
        self._e_fric += e_f + f1
        out = f if f.dtype == np.float64 and f.flags.c_contiguous else np.zeros(f.shape)
        bufs = self._pooled("scatter", (self._scatter_cuts.size - 2, out.shape[0], 3), np.float64, None)
        self.n_active = (_kn._scatter_entries_par if self._par else _kn._scatter_entries)(
            self._el, self._e_node, self._e_seg, self._e_t, self._e_fn, self._e_n, self._e_ft, self._e_live,
            self._perm_n, self._scatter_cuts, out, bufs)
        if out is not f:
            f += out
        t2 = time.perf_counter()
        self.search_time_s += t1 - t0
        self.force_time_s += t2 - t1

    def _internal(self, a: np.ndarray, name: str) -> np.ndarray:
        """Node array ``a`` (N, 3) in the contact's memory order (pooled: overwritten next step)."""
        out = self._pooled("own_" + name, (self._perm_n.shape[0], 3), np.float64, None)
        (_kn._gather_rows_par if self._par else _kn._gather_rows)(
            np.ascontiguousarray(a, np.float64), self._perm_n, out)
        return out

    def _model_nodes(self, a: np.ndarray) -> np.ndarray:
        """Per-node array ``a`` in the model's order."""
        out = np.empty_like(a)
        out[self._perm_n] = a
        return out

    def stable_dt(self) -> float:
        """Stable step of the penalty springs [s]: ``sqrt(min over nodes of m / (8 w max(k_n, k_t)))``,
        ``w`` the node's largest entry weight with both sides (1/2 times its share of the median
        element length between similar chains, times ``(min(r_A, r_B) / r_median)^2`` with the
        default penalty), also with ``sides="one"``.

        One side's entries carry both halves of that weight between the two chains: an entry of
        weight ``w`` adds ``2 w k`` to its node's row of the stiffness's absolute row sums and
        ``2 w k (1 - t)``, ``2 w k t`` to its partner element's nodes'. Per partner chain a node
        then sums about ``2 k`` times its share either way: as the entries' node (one side) or
        half as their node and half as a partner element's (both sides), so the same step bounds
        the same largest eigenvalue.

        For a node of weight 1/2 that is the group pairing's ``sqrt(m / (4 k))`` with the node's own
        mass. A fibre end carries half a node's stiffness with half its mass, so it does not set a
        shorter step, where the group pairing's step is set by the lightest node, a fibre end of the
        thinnest fibre: 1.41x longer on the ring-spun yarn (1 mm: 1.43e-4 against 1.01e-4 s), the
        same forces within 0.4 % at 10, 20 and 30 % strain at 20 mm/min, energy error 2.1e-6 at 30 %
        (docs/solver.md, "Contact: node against partner chain").
        """
        k = max(self.stiffness_N_m, self.tangential_stiffness_N_m)
        ok = (self._node_chain >= 0) & (self._m > 0)
        if not (k > 0 and ok.any()):
            return math.inf
        w_row = self._weights["both"].max(axis=1)
        w_node = w_row[self._node_chain[ok]] * self._node_len[ok] / self._l_med
        live = w_node > 0
        if not live.any():
            return math.inf
        m_over_w = float((self._m[ok][live] / w_node[live]).min())
        return math.sqrt(m_over_w / (8.0 * k)) * damped_step_factor(self.damping_ratio)

    def outputs(self) -> dict[str, np.ndarray]:
        """Contact measures of the last step, as :meth:`BeamContact.outputs`; ``contact_count``
        and ``sliding_count`` count entries (node, partner chain) in contact."""
        n = self._m.shape[0]
        fn = np.zeros(n)
        ft = np.zeros(n)
        _kn._entry_magnitudes(self._el, self._e_node, self._e_seg, self._e_t, self._e_fn, self._e_ft, fn, ft)
        inc = fn > 0
        nf = int(self._fibre.max()) + 1 if self._fibre.size else 0
        ok = self._node_fibre >= 0
        nfib = self._node_fibre[ok]
        tot_n = np.bincount(nfib, weights=fn[ok], minlength=nf)
        tot_t = np.bincount(nfib, weights=ft[ok], minlength=nf)
        cnt = np.bincount(nfib, weights=inc[ok].astype(float), minlength=nf).astype(np.int64)
        mean_n = np.where(cnt > 0, tot_n / np.maximum(cnt, 1), 0.0)
        mean_t = np.where(cnt > 0, tot_t / np.maximum(cnt, 1), 0.0)
        act = self._e_fn > 0
        fn, ft, inc = self._model_nodes(fn), self._model_nodes(ft), self._model_nodes(inc)
        return {"normal_force_N": fn, "friction_force_N": ft, "in_contact": inc,
                "fibre_normal_force_N": tot_n, "fibre_friction_force_N": tot_t,
                "fibre_nodes_in_contact": cnt, "fibre_mean_normal_force_N": mean_n,
                "fibre_mean_friction_force_N": mean_t,
                "contact_count": np.array(int(act.sum())),
                "sliding_count": np.array(int((act & self._slip).sum())),
                "nodes_in_contact": np.array(int(inc.sum())),
                "friction_dissipated_J": np.array(self._e_fric),
                "contact_damping_J": np.array(self._e_damp)}

    def history_row(self) -> dict[str, float]:
        """Scalars for a history record, as :meth:`BeamContact.history_row` (counts of entries)."""
        o = self.outputs()
        return {"contact_count": float(o["contact_count"]), "sliding_count": float(o["sliding_count"]),
                "nodes_in_contact": float(o["nodes_in_contact"]), "friction_dissipated_J": float(self._e_fric),
                "contact_damping_J": float(self._e_damp), "contact_elastic_J": float(self._e_el)}

    def get_state(self) -> dict:
        """Pair list, entries with their friction history, and energy accumulators, in the
        model's node, element and chain numbers (entries sorted by node, then chain; pairs
        lexicographically)."""
        d = {"pairs": self.pairs, "x_ref": self._model_nodes(self._x_ref),
             "e_el": self._e_el, "e_damp": self._e_damp, "e_fric": self._e_fric, "e_off": self._e_off,
             "n_rebuilds": self.n_rebuilds, "n_partial_rebuilds": self.n_partial_rebuilds,
             "pairing": self.pairing, "sides": self._sides_used, "steps_since": self._steps_since,
             "axial_now": self._axial_now}
        for key in _ELEMENT_STATE_KEYS:
            d[key] = np.empty_like(getattr(self, "_" + key))
            d[key][self._perm_e] = getattr(self, "_" + key)
        d.update(_renumbered_entries({key: getattr(self, "_" + key) for key in _STATE_KEYS},
                                     self._perm_n, self._chain_to_model, self._perm_e))
        return d

    def set_state(self, d: dict) -> None:
        """Restore :meth:`get_state` output (after :meth:`prepare` on the same system)."""
        if not self._prepared:
            raise _input_error("call prepare() before set_state()")
        self._check_state_pairing(d, "groups")  # (a segment-pair state before 2026-12-22 does not say)
        was = str(d.get("sides", "both"))  # (a node-chain state before 2026-12-25 does not say)
        if self.sides == "auto" and was in ("one", "both"):
            self._use_sides(was)
        elif was != self.sides:
            raise _input_error(f'this state is from a node-chain contact with sides = "{was}", not "{self.sides}": '
                               f'set [contact] sides = "{was}" or "auto" in the scene to resume it (every '
                               'node-chain contact ran both sides before 2026-12-25)')
        pairs = np.ascontiguousarray(d["pairs"], np.int64).reshape(-1, 2)
        ent = {key: np.asarray(d[key]) for key in _STATE_KEYS}
        n, e = self._m.shape[0], self._el.shape[0]
        bad = [key for key, val, hi in (("pairs", pairs, e), ("e_node", ent["e_node"], n), ("e_seg", ent["e_seg"], e),
                                        ("e_chain", ent["e_chain"], self._chain_from_model.shape[0]))
               if val.size and (val.min() < 0 or val.max() >= hi)]
        x_ref = np.asarray(d["x_ref"], np.float64)
        # (a key missing from an older state gets its default in _restore_list_state)
        per_el = {key: np.asarray(d[key], np.float64) for key in _ELEMENT_STATE_KEYS if key in d}
        bad += [key for key, val in per_el.items() if val.shape != (e,)]
        if bad or x_ref.shape != (n, 3):
            raise _input_error(f"state does not fit this model ({n} nodes, {e} elements): "
                               f"{', '.join(bad) or 'x_ref'} out of range or of another shape")
        # into the contact's numbers and order (entries by node, then chain; pairs lexicographic)
        d = dict(d, x_ref=x_ref[self._perm_n], **{key: val[self._perm_e] for key, val in per_el.items()})
        ent = _renumbered_entries(ent, self._inv_n, self._chain_from_model, self._inv_e)
        self._pairs = _renumbered_pairs(pairs, self._inv_e)
        self._g_ref = np.zeros(self._pairs.shape[0])
        self._restore_list_state(d)
        for key in _STATE_KEYS:
            setattr(self, "_" + key, ent[key])
        q = self._e_node.shape[0]
        self._scatter_cuts = _scatter_cuts(q)
        self._n_ent = q
        self._node_disp[:] = 0.0
        self._disp_el[:] = 0.0
        self._sigma = 1.0

    @property
    def pairs(self) -> np.ndarray:
        """(P, 2) int64 candidate element pairs of the current Verlet list, in the model's element
        numbers, sorted lexicographically (a copy)."""
        return _renumbered_pairs(self._pairs, self._perm_e)

    @property
    def n_entries(self) -> int:
        """Number of entries (node, partner chain) of the current list."""
        return int(self._n_ent)
