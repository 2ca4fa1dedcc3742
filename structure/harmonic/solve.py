"""The boom's harmonic-balance residual, its analytic Jacobian, and a damped Newton solver.

The boom (``structure.boom``) under a harmonic force ``F sin(w t)`` on one node, in its
orbit state (no gravity) or its Earth state (gravity ``g_eff`` on every node; a free base
then carries the soft fixture's support ``-(sum m_i) g_eff``, as ``structure.simulate``
applies it), is sought as a periodic motion of ``H`` harmonics and a constant term
(``structure.harmonic.aft``): node ``i``'s displacement has coefficients ``Q[i]``.  The
balance of every node, projected on the basis (Galerkin), is::

    R = w^2 M Q D^2' + B' Qf(Q, w) - Fs - F e_drive = 0

with ``M`` the masses, ``B`` the links' incidence (``+1`` on the outer node, ``-1`` on the
inner one), ``Qf`` the links' force coefficients by AFT from their relative motion
``d = B Q``, ``w_rel = w d D'``, ``Fs`` the static forces (constant term) and the drive in the
``sin`` coefficient of the driven node.  The Jacobian is analytic from the laws' slopes at
the samples (``aft.coefficient_jacobian``)::

    dR/dQ = w^2 M (x) D^2 + sum_j (B_j' B_j) (x) (P Kx_j E + w P Kv_j E D)
    dR/dw = 2 w M Q D^2' + B' (P (Kv * (E D d' )))'          dR/dF = -e_drive,sin

The chain couples each node only to its neighbours, so ``dR/dQ`` is block-tridiagonal in
blocks of ``2H + 1`` (:class:`Bands`): it is factored as a band (LAPACK ``dgbtrf``) or, for
large blocks, block by block along the chain, never as a full matrix; the links' linear
terms enter by their exact coefficients (``k q + w c D q``), only the rest of each law is
evaluated over the period.

A free base makes the chain's mean position arbitrary (a rigid-body motion): the base's
constant term is then fixed at its static value, replacing the base's constant balance,
which is the sum of the others (internal forces cancel, the drive has no mean).

Non-smooth laws: a Coulomb term with ``v_slip > 0`` is already a ramp (continuous, kinks in
its slope) and is used as it is.  An ideal step (``v_slip = 0``) has no usable slope and an
AFT error of order ``1/Nt``; :func:`problem` then asks for a stated regularisation,
:func:`regularize`, that gives every such term the ramp width ``v_slip`` [m/s] -- the same
regularised boom must then be used by any time integration it is compared with.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg.lapack as lapack
from numpy.typing import NDArray

from joints.errors import InputError, NumericalError, OutOfRangeError
from joints.laws.surface import Surface
from joints.laws.terms import Linear
from structure.boom import Boom, Link
from structure.harmonic.aft import Basis, basis, coefficient_jacobian, evaluate, periodic_hook
from structure.linear import linearize
from structure.statics import reference_state

Array = NDArray[np.float64]
STATES = ("orbit", "earth")
#: Newton: residual tolerance relative to the force scale, iteration limit
NEWTON_RTOL = 1e-9
NEWTON_MAXITER = 40


def ideal_steps(boom: Boom) -> list[int]:
    """Links (1-based) with a term that has a ``v_slip`` parameter at 0 and a step at rest."""
    out = []
    for j, lk in enumerate(boom.links, start=1):
        if isinstance(lk.law, Surface):
            for t in lk.law.terms:
                if "v_slip" in t.PARAMS and t.params["v_slip"] == 0.0 and bool(t.kinks(0.0, 0.0)):
                    out.append(j)
                    break
    return out


def regularize(boom: Boom, v_slip: float) -> Boom:
    """The boom with every term's ideal step (``v_slip = 0``) replaced by a ramp of width ``v_slip``.

    Parameters
    ----------
    boom : Boom
    v_slip : float  [m/s]   > 0, the regularisation (a friction force ``fc clip(v / v_slip)``)
    """
    if not (isinstance(v_slip, (int, float)) and math.isfinite(v_slip) and v_slip > 0):
        raise InputError(f"regularisation v_slip must be > 0 m/s, got {v_slip!r}")
    links = []
    for lk in boom.links:
        law = lk.law
        if isinstance(law, Surface):
            terms = tuple(t.replace(v_slip=float(v_slip))
                          if "v_slip" in t.PARAMS and t.params["v_slip"] == 0.0 else t
                          for t in law.terms)
            law = Surface(terms, law.valid)
        links.append(Link(law, lk.kind, lk.source))
    return boom.replace(links=tuple(links))


@dataclass(frozen=True, eq=False)
class Problem:
    """A boom set up for harmonic balance.

    Parameters
    ----------
    boom : Boom   as analysed (gravity off in orbit)
    state : str   "orbit" or "earth"
    basis : Basis   harmonics and time samples
    node : int   driven node, 1-based (0: a free base)
    free : bool   free base (degree of freedom 0)
    m : ndarray (n_dof,)  [kg]   masses, a free base first
    inner, outer : ndarray (N,) int   degrees of freedom each link joins (-1: fixed base)
    static : ndarray (n_dof,)  [N]   constant external forces (weights, fixture support)
    x_static : ndarray (n_dof,)  [m]   the static state (a free base at 0)
    drive : int   degree of freedom of the driven node
    K_lin, C_lin : ndarray (n_dof, n_dof)   the tangent stiffness and damping about the
        static state (``structure.linear``): initial guesses and scales
    """

    boom: Boom
    state: str
    basis: Basis
    node: int
    free: bool
    m: Array
    inner: NDArray[np.intp]
    outer: NDArray[np.intp]
    static: Array
    x_static: Array
    drive: int
    K_lin: Array
    C_lin: Array

    @property
    def n_dof(self) -> int:
        """Degrees of freedom (nodes, and a free base)."""
        return int(self.m.size)

    @property
    def n_unknowns(self) -> int:
        """Fourier unknowns ``n_dof (2H + 1)``."""
        return self.n_dof * self.basis.n_coeff

    @property
    def node_slice(self) -> slice:
        """Degrees of freedom of the nodes 1..N."""
        return slice(int(self.free), self.n_dof)

    @cached_property
    def groups(self) -> tuple[tuple[Any, NDArray[np.intp]], ...]:
        """Links that share one law (equal surfaces, or the same law object), evaluated together.

        A law with internal states (the ``periodic_force`` hook) is a group of its own.
        """
        out: list[tuple[Any, list[int]]] = []
        for j, lk in enumerate(self.boom.links):
            law = lk.law
            for g_law, idx in out:
                if periodic_hook(law) is None and _same_law(law, g_law):
                    idx.append(j)
                    break
            else:
                out.append((law, [j]))
        return tuple((g, np.array(idx, dtype=np.intp)) for g, idx in out)

    @cached_property
    def group_names(self) -> tuple[str, ...]:
        """The links of each of :attr:`groups`, as named in errors."""
        return tuple(("link " if idx.size == 1 else "links ") + ", ".join(str(j + 1) for j in idx)
                     for _, idx in self.groups)

    @cached_property
    def split(self) -> tuple[Array, Array, tuple[tuple[Any, NDArray[np.intp], str], ...]]:
        """The links' linear terms, and the laws that remain for the time domain.

        A surface's ``linear`` terms ``k x + c v`` have exact coefficients ``k q + w c D q``
        (no time samples needed); they are taken out of :attr:`groups`.

        Returns
        -------
        k : ndarray (N,)  [N/m]   the links' linear stiffness
        c : ndarray (N,)  [N s/m]   the links' linear damping
        rest : tuple of (law, links, name)   the groups' remaining laws (a surface without
            its linear terms; groups that were linear only are left out)
        """
        n = self.boom.n_nodes
        k, c = np.zeros(n), np.zeros(n)
        rest = []
        for (law, idx), name in zip(self.groups, self.group_names, strict=True):
            if isinstance(law, Surface):
                lin = [t for t in law.terms if type(t) is Linear]
                if lin:
                    k[idx] = sum(float(t.k) for t in lin)
                    c[idx] = sum(float(t.c) for t in lin)
                    others = tuple(t for t in law.terms if type(t) is not Linear)
                    law = Surface(others, law.valid) if others else None
            if law is not None:
                rest.append((law, idx, name))
        for a in (k, c):
            a.setflags(write=False)
        return k, c, tuple(rest)

    @cached_property
    def memory(self) -> bool:
        """Some link's law has internal states (the ``periodic_force`` hook)."""
        return any(periodic_hook(law) is not None for law, _ in self.groups)

    @cached_property
    def mass_d2(self) -> Array:
        """``M (x) D^2`` (n_unknowns, n_unknowns): the inertia's Jacobian over ``w^2``."""
        out: Array = np.asarray(np.kron(np.diag(self.m), self.basis.D @ self.basis.D), dtype=float)
        out.setflags(write=False)
        return out

    def link_motion(self, Q: Array) -> Array:
        """Relative displacement coefficients of every link (N, 2H+1) [m]."""
        inner = np.where(self.inner[:, None] >= 0, Q[np.maximum(self.inner, 0)], 0.0)
        return Q[self.outer] - inner


def _same_law(a: Any, b: Any) -> bool:
    if a is b:
        return True
    if isinstance(a, Surface) and isinstance(b, Surface):
        try:
            return bool(a == b)
        except (TypeError, ValueError):
            return False
    return False


def problem(boom: Boom, state: str = "orbit", node: int | None = None, harmonics: int = 5,
            n_time: int | None = None) -> Problem:
    """Set up the harmonic balance of a boom (module notes).

    Parameters
    ----------
    boom : Boom
    state : str   "orbit" (default, no gravity) or "earth" (the boom's gravity, about the
        1 g equilibrium of ``structure.statics``)
    node : int, optional   driven node, 1..N (0: a free base); default the tip N
    harmonics : int   H >= 1
    n_time : int, optional   time samples per period (default ``aft.default_samples``)

    Raises
    ------
    InputError
        A state or node that does not exist, or a law with an ideal step (``v_slip = 0``)
        that has not been regularised (:func:`regularize`).
    """
    if not isinstance(boom, Boom):
        raise InputError(f"boom must be a structure.boom.Boom, got {type(boom).__name__}")
    if state not in STATES:
        raise InputError(f"state must be 'orbit' or 'earth', got {state!r}")
    free = boom.base == "free"
    n = boom.n_nodes
    node = n if node is None else node
    lo = 0 if free else 1
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not lo <= node <= n:
        raise InputError(f"node {node!r} does not exist: the boom has nodes 1..{n}"
                         + (" (0: its free base)" if free else ""))
    steps = ideal_steps(boom)
    if steps:
        raise InputError(f"{boom.source}: link(s) {', '.join(map(str, steps))}: ideal Coulomb "
                         "step (v_slip = 0) has no slope for harmonic balance; regularise it "
                         "with a stated ramp width v_slip > 0 (--v-slip)")
    b = basis(harmonics, n_time)
    if state == "earth" and boom.g_eff == 0.0:
        raise InputError(f"{boom.source}: state 'earth' needs gravity (g != 0 and offload < 1)")
    sim = boom if state == "earth" else boom.in_orbit()
    eq = reference_state(boom, state)
    m = np.array(([boom.base_mass] if free else []) + list(boom.masses), float)
    outer = np.arange(n) + int(free)
    inner = outer - 1
    static = m * sim.g_eff
    if free and sim.g_eff != 0.0:
        static[0] = m[0] * sim.g_eff - float(np.sum(m)) * sim.g_eff  # the fixture's support
    x_static = np.concatenate([[0.0], eq.x]) if free else np.asarray(eq.x, float)
    if any(periodic_hook(lk.law) is not None for lk in sim.links):
        # laws with memory have no tangent: their small-amplitude describing function
        # (as structure.modes), the start of backbones and of the continuation's guesses
        from structure.modes import MEMORY_TANGENT_AMPLITUDE

        lin = linearize(sim, eq, "secant", MEMORY_TANGENT_AMPLITUDE, 1.0)
    else:
        lin = linearize(sim, eq)
    return Problem(sim, state, b, int(node), free, m, inner, outer, static, x_static,
                   int(node) if free else int(node) - 1, lin.K, lin.C)


@dataclass(frozen=True, eq=False)
class Bands:
    """A block-tridiagonal matrix: the Jacobian of a chain of links.

    Parameters
    ----------
    diag : ndarray (n_dof, 2H+1, 2H+1)   diagonal blocks ``A[k, k]``
    lower : ndarray (n_dof-1, 2H+1, 2H+1)   ``A[k+1, k]``
    upper : ndarray (n_dof-1, 2H+1, 2H+1)   ``A[k, k+1]``
    """

    diag: Array
    lower: Array
    upper: Array

    @property
    def n(self) -> int:
        """Rows (and columns)."""
        return int(self.diag.shape[0] * self.diag.shape[1])

    def scaled(self, a: float) -> Bands:
        """``a A``."""
        return Bands(a * self.diag, a * self.lower, a * self.upper)

    def finite(self) -> bool:
        """Every entry is finite."""
        return bool(np.isfinite(self.diag).all() and np.isfinite(self.lower).all()
                    and np.isfinite(self.upper).all())

    def dense(self) -> Array:
        """The full matrix (n, n)."""
        nd, nc = self.diag.shape[:2]
        A = np.zeros((nd, nc, nd, nc))
        k = np.arange(nd)
        A[k, :, k, :] = self.diag
        if nd > 1:
            A[k[1:], :, k[:-1], :] = self.lower
            A[k[:-1], :, k[1:], :] = self.upper
        return A.reshape(nd * nc, nd * nc)

    def matvec(self, x: Array) -> Array:
        """``A x`` for ``x`` (n,) or (n, m)."""
        nd, nc = self.diag.shape[:2]
        X = x.reshape(nd, nc, -1)
        Y = self.diag @ X
        if nd > 1:
            Y[1:] += self.lower @ X[:-1]
            Y[:-1] += self.upper @ X[1:]
        return Y.reshape(x.shape)

    def factor(self) -> Factor:
        """LU factors: of the band (LAPACK ``dgbtrf``, half-bandwidth ``2 (2H+1) - 1``) for
        up to ``BAND_MAX_COEFF`` coefficients per block, else block by block along the chain
        (block LU, each Schur complement ``S_k+1 = A[k+1,k+1] - A[k+1,k] S_k^-1 A[k,k+1]``
        factored with partial pivoting, ``dgetrf``), whose cost grows as ``(2H+1)^3`` per
        block rather than the band's ``(2H+1)^3`` per block with a far larger constant.

        Raises
        ------
        numpy.linalg.LinAlgError
            A singular matrix (or a singular Schur complement).
        """
        nd, nc = self.diag.shape[:2]
        if nc > BAND_MAX_COEFF and nd > 1:
            return _block_factor(self)
        kl, rows, cols = _band_index(nd, nc)
        n = nd * nc
        ab = np.zeros((3 * kl + 1, n))
        flat = ab.reshape(-1)
        parts = [self.diag.reshape(-1)]
        if nd > 1:
            parts += [self.lower.reshape(-1), self.upper.reshape(-1)]
        flat[(2 * kl + rows - cols) * n + cols] = np.concatenate(parts)
        lu, piv, info = lapack.dgbtrf(ab, kl, kl, overwrite_ab=1)
        if info != 0:
            raise np.linalg.LinAlgError("singular matrix")
        return Factor(self, lu, piv, kl)


#: largest block (coefficients 2H+1) factored as a band; larger ones block by block
BAND_MAX_COEFF = 21


def _block_factor(A: Bands) -> Factor:
    nd = A.diag.shape[0]
    lus: list[tuple[Array, NDArray[np.int32]]] = []
    G = np.empty_like(A.upper)
    S = A.diag[0]
    for k in range(nd):
        lu, piv, info = lapack.dgetrf(S)
        if info != 0:
            raise np.linalg.LinAlgError("singular matrix")
        lus.append((lu, piv))
        if k == nd - 1:
            break
        G[k] = lapack.dgetrs(lu, piv, A.upper[k])[0]
        S = A.diag[k + 1] - A.lower[k] @ G[k]
    return Factor(A, np.empty((0, 0)), np.empty(0, np.int32), -1, (lus, G))


@functools.lru_cache(maxsize=32)
def _band_index(nd: int, nc: int) -> tuple[int, NDArray[np.intp], NDArray[np.intp]]:
    """Half-bandwidth and the (row, column) of every block entry, in the order of
    ``diag``, ``lower``, ``upper`` flattened."""
    a, b = np.meshgrid(np.arange(nc), np.arange(nc), indexing="ij")
    k = np.arange(nd)[:, None, None]
    rows = [(k * nc + a).ravel()]
    cols = [(k * nc + b).ravel()]
    if nd > 1:
        k1 = k[:-1]
        rows += [((k1 + 1) * nc + a).ravel(), (k1 * nc + a).ravel()]
        cols += [(k1 * nc + b).ravel(), ((k1 + 1) * nc + b).ravel()]
    kl = 2 * nc - 1 if nd > 1 else nc - 1
    return kl, np.concatenate(rows), np.concatenate(cols)


@dataclass(frozen=True, eq=False)
class Factor:
    """LU factors of a :class:`Bands` matrix (:meth:`Bands.factor`)."""

    A: Bands
    lu: Array
    piv: NDArray[np.int32]
    kl: int
    blocks: tuple[list[tuple[Array, NDArray[np.int32]]], Array] | None = None

    def solve(self, rhs: Array) -> Array:
        """``A^-1 rhs`` for ``rhs`` (n,) or (n, m)."""
        b = rhs.reshape(rhs.shape[0], -1)
        if self.blocks is not None:
            lus, G = self.blocks
            nd = len(lus)
            R = b.reshape(nd, -1, b.shape[1])
            Y = np.empty_like(R)
            for k in range(nd):
                r = R[k] if k == 0 else R[k] - self.A.lower[k - 1] @ Y[k - 1]
                Y[k] = lapack.dgetrs(lus[k][0], lus[k][1], r)[0]
            for k in range(nd - 2, -1, -1):
                Y[k] -= G[k] @ Y[k + 1]
            return Y.reshape(rhs.shape)
        x, info = lapack.dgbtrs(self.lu, self.kl, self.kl, b, self.piv)
        if info != 0:
            raise np.linalg.LinAlgError("dgbtrs failed")
        return x.reshape(rhs.shape)

    def bordered(self, c: Array, t: Array, s: float, r: Array, g: float) -> tuple[Array, float]:
        """Solve ``[[A, c], [t', s]] [x; y] = [r; g]`` (a continuation's bordered system).

        Block elimination (``A [a, b] = [r, c]``, ``y = (g - t a) / (s - t b)``,
        ``x = a - b y``) with one step of iterative refinement on the residual of the whole
        system; where the residual then still exceeds ``1e-11`` of the system's scale (a
        nearly singular ``A``), the bordered matrix is solved densely.

        Raises
        ------
        numpy.linalg.LinAlgError
            A singular bordered matrix.
        """
        ab = self.solve(np.column_stack([r, c]))
        a, b = ab[:, 0], ab[:, 1]
        den = s - float(t @ b)
        if den == 0.0 or not math.isfinite(den):
            return self._dense(c, t, s, r, g)
        y = (g - float(t @ a)) / den
        x = a - b * y
        for k in range(2):
            Ax = self.A.matvec(x)
            rr = r - Ax - c * y
            rg = g - float(t @ x) - s * y
            size = max(float(np.max(np.abs(Ax))) + float(np.max(np.abs(c))) * abs(y),
                       float(np.max(np.abs(r))), abs(g), 1e-300)
            err = max(float(np.max(np.abs(rr))), abs(rg)) / size
            if k == 1 or err <= 1e-15:
                break
            da = self.solve(rr)
            dy = (rg - float(t @ da)) / den
            x, y = x + (da - b * dy), y + dy
        if not err <= 1e-11:
            return self._dense(c, t, s, r, g)
        return x, y

    def _dense(self, c: Array, t: Array, s: float, r: Array, g: float) -> tuple[Array, float]:
        n = self.A.n
        M = np.empty((n + 1, n + 1))
        M[:n, :n] = self.A.dense()
        M[:n, n] = c
        M[n, :n] = t
        M[n, n] = s
        z = np.linalg.solve(M, np.concatenate([r, [g]]))
        return z[:n], float(z[n])


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Residual and derivatives at one point.

    Parameters
    ----------
    R : ndarray (n_unknowns,)  [N]   residual (a free base's mean row replaced, module notes)
    bands : Bands   dR/dQ, block-tridiagonal (``J`` is its full form)
    dw : ndarray (n_unknowns,)   dR/dw  [N s/rad]
    dF : ndarray (n_unknowns,)   dR/dF
    Kx, Kv : ndarray (n_unknowns, n_unknowns) or None   the links' coefficient Jacobians on displacement
        and on velocity coefficients (for Hill's method, None without it), before the base row is
        replaced
    scale : float  [N]   force scale of the residual
    """

    R: Array
    bands: Bands
    dw: Array
    dF: Array
    Kx: Array | None
    Kv: Array | None
    scale: float

    @cached_property
    def J(self) -> Array:
        """dR/dQ (n_unknowns, n_unknowns)."""
        return self.bands.dense()


def _add_link(Jm: Array, blk: Array, i: int, o: int, nc: int) -> None:
    so = slice(o * nc, (o + 1) * nc)
    Jm[so, so] += blk
    if i >= 0:
        si = slice(i * nc, (i + 1) * nc)
        Jm[si, si] += blk
        Jm[so, si] -= blk
        Jm[si, so] -= blk


def _add_links(pb: Problem, Jm: Array, blocks: Array) -> None:
    """Add every link's block (N, nc, nc) into ``Jm`` (n_unknowns, n_unknowns) by incidence.

    A chain: the outer degrees of freedom are distinct, and so are the inner ones, so each
    of the four fancy-indexed additions touches every block at most once.
    """
    nc, nd = pb.basis.n_coeff, pb.n_dof
    J4 = Jm.reshape(nd, nc, nd, nc)
    o, i = pb.outer, pb.inner
    has = i >= 0
    J4[o, :, o, :] += blocks
    if np.any(has):
        oh, ih, bh = o[has], i[has], blocks[has]
        J4[ih, :, ih, :] += bh
        J4[oh, :, ih, :] -= bh
        J4[ih, :, oh, :] -= bh


def link_samples(pb: Problem, Q: Array, w: float) -> tuple[Array, Array, Array]:
    """The links' relative motion over the period.

    Returns
    -------
    dl : ndarray (N, 2H+1)  [m]   relative displacement coefficients
    xs : ndarray (N, Nt)  [m]   relative displacement samples
    vs : ndarray (N, Nt)  [m/s]   relative velocity samples
    """
    b = pb.basis
    dl = pb.link_motion(Q)
    return dl, dl @ b.E.T, w * (dl @ b.ED.T)


def link_laws(pb: Problem, xs: Array, vs: Array, period: float
              ) -> tuple[Array, Array | list[Array], Array | list[Array]]:
    """Every link's force and slopes over the period (``aft.evaluate``), links of one law at once.

    Parameters
    ----------
    pb : Problem
    xs, vs : ndarray (N, Nt)  [m], [m/s]   the links' relative motion (:func:`link_samples`)
    period : float  [s]

    Returns
    -------
    f : ndarray (N, Nt)  [N]
    kx, kv : ndarray (N, Nt) of local slopes [N/m], [N s/m]; or, when some law has
        internal states, lists of N arrays, (Nt,) local slopes or (Nt, Nt) sensitivities
    """
    n, nt = xs.shape
    if not (np.isfinite(xs).all() and np.isfinite(vs).all()):
        j = int(np.flatnonzero(~(np.isfinite(xs) & np.isfinite(vs)).all(axis=1))[0])
        raise NumericalError(f"link {j + 1}: the motion is not finite (the solution diverged)")
    f = np.empty((n, nt))
    kx = np.empty((n, nt))
    kv = np.empty((n, nt))
    full: dict[int, tuple[Array, Array]] = {}
    for (law, idx), name in zip(pb.groups, pb.group_names, strict=True):
        if idx.size == 1:
            j = int(idx[0])
            fj, kxj, kvj = evaluate(law, xs[j], vs[j], period, what=name, checked=True)
            f[j] = fj
            if kxj.ndim == 1 and kvj.ndim == 1:
                kx[j], kv[j] = kxj, kvj
            else:
                full[j] = (kxj, kvj)
                kx[j] = kv[j] = 0.0
            continue
        try:
            fg, kxg, kvg = evaluate(law, xs[idx].ravel(), vs[idx].ravel(), period, what=name,
                                    checked=True)
        except (NumericalError, OutOfRangeError):
            # name the very link: evaluate them one by one (this raises)
            for j in idx:
                evaluate(law, xs[j], vs[j], period, what=f"link {int(j) + 1}")
            raise
        f[idx] = fg.reshape(idx.size, nt)
        kx[idx] = kxg.reshape(idx.size, nt) if kxg.shape == fg.shape else kxg
        kv[idx] = kvg.reshape(idx.size, nt) if kvg.shape == fg.shape else kvg
    bad = ~(np.isfinite(f) & np.isfinite(kx) & np.isfinite(kv)).all(axis=1)
    bad |= np.array([j in full and not (np.isfinite(full[j][0]).all()
                                        and np.isfinite(full[j][1]).all()) for j in range(n)])
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise NumericalError(f"link {j + 1}: the law gave a non-finite force or slope over the "
                             f"period (|x| up to {float(np.max(np.abs(xs[j]))):.3g} m)")
    if not full:
        return f, kx, kv
    kxl = [full[j][0] if j in full else kx[j] for j in range(n)]
    kvl = [full[j][1] if j in full else kv[j] for j in range(n)]
    return f, kxl, kvl


def evaluate_point(pb: Problem, Q: Array, w: float, F: float, hill: bool = False) -> Evaluation:
    """Residual, Jacobian and parameter derivatives of the harmonic balance.

    The links' linear terms enter by their exact coefficients (``Problem.split``); the rest of
    every law is evaluated over the period (AFT), the links of one law at once, and their
    coefficient Jacobians ``P Kx E + w P Kv E D`` of local slopes are formed for all links at
    once from the slopes' Fourier moments (``aft.Basis.slope_blocks``) and added into the
    blocks of the chain's block-tridiagonal ``dR/dQ`` (:class:`Bands`).

    Parameters
    ----------
    pb : Problem
    Q : ndarray (n_dof, 2H+1)  [m]   displacement coefficients
    w : float  [rad/s]   excitation frequency
    F : float  [N]   force amplitude of ``F sin(w t)`` on the driven node
    hill : bool   also return the links' coefficient Jacobians (``Kx``, ``Kv``)
    """
    if hill or pb.memory:
        return _evaluate_dense(pb, Q, w, F, hill)
    b = pb.basis
    nc, nd, nt = b.n_coeff, pb.n_dof, b.n_time
    kl, cl, rest = pb.split
    period = 2.0 * math.pi / w
    dl, xs, vs = link_samples(pb, Q, w)
    if not (np.isfinite(xs).all() and np.isfinite(vs).all()):
        j = int(np.flatnonzero(~(np.isfinite(xs) & np.isfinite(vs)).all(axis=1))[0])
        raise NumericalError(f"link {j + 1}: the motion is not finite (the solution diverged)")
    dD = dl @ b.D.T                              # phase derivative's coefficients (N, nc)
    wc = w * cl
    fc = kl[:, None] * dl + wc[:, None] * dD     # (N, nc)
    fs = kl[:, None] * xs + cl[:, None] * vs     # the linear forces' samples (for the scale)
    blocks = kl[:, None, None] * np.eye(nc) + wc[:, None, None] * b.D
    dfw = cl[:, None] * dD
    if rest:
        idx = np.concatenate([g[1] for g in rest])
        m = idx.size
        f = np.empty((m, nt))
        kx = np.empty((m, nt))
        kv = np.empty((m, nt))
        pos = 0
        for law, gi, name in rest:
            sl = slice(pos, pos + gi.size)
            pos += gi.size
            try:
                fg, kxg, kvg = evaluate(law, xs[gi].ravel(), vs[gi].ravel(), period, what=name,
                                        checked=True)
            except (NumericalError, OutOfRangeError):
                for j in gi:                     # name the very link (this raises)
                    evaluate(law, xs[j], vs[j], period, what=f"link {int(j) + 1}")
                raise
            f[sl] = fg.reshape(gi.size, nt)
            kx[sl] = np.broadcast_to(kxg, fg.shape).reshape(gi.size, nt)
            kv[sl] = np.broadcast_to(kvg, fg.shape).reshape(gi.size, nt)
        bad = ~(np.isfinite(f) & np.isfinite(kx) & np.isfinite(kv)).all(axis=1)
        if bad.any():
            j = int(idx[np.flatnonzero(bad)[0]])
            raise NumericalError(f"link {j + 1}: the law gave a non-finite force or slope over "
                                 f"the period (|x| up to {float(np.max(np.abs(xs[j]))):.3g} m)")
        fs[idx] += f
        fc[idx] += f @ b.P.T
        blocks[idx] += b.slope_blocks(kx) + w * (b.slope_blocks(kv) @ b.D)
        dfw[idx] += (kv * (vs[idx] / w)) @ b.P.T
    D2 = b.D @ b.D
    MQ = pb.m[:, None] * (Q @ D2.T)
    R = (w * w) * MQ
    R[:, 0] -= pb.static
    R[pb.drive, 2] -= F
    o, i = pb.outer, pb.inner
    has = i >= 0
    R[o] += fc
    R[i[has]] -= fc[has]
    dw = (2.0 * w) * MQ
    dw[o] += dfw
    dw[i[has]] -= dfw[has]
    # the chain: link j joins i_j = o_j - 1 and o_j, so that A[o_j, i_j] = A[i_j, o_j] = -block_j
    diag = (w * w) * pb.m[:, None, None] * D2
    diag[o] += blocks
    diag[i[has]] += blocks[has]
    lower = np.zeros((nd - 1, nc, nc))
    lower[i[has]] = -blocks[has]
    upper = lower.copy()
    fmax = float(np.max(np.abs(fs))) if fs.size else 0.0
    nu = nd * nc
    dF = np.zeros(nu)
    dF[pb.drive * nc + 2] = -1.0
    R = R.ravel()
    dw = dw.ravel()
    if pb.free:
        R[0] = Q[0, 0] - pb.x_static[0]
        diag[0, 0] = 0.0
        diag[0, 0, 0] = 1.0
        if nd > 1:
            upper[0, 0] = 0.0
        dw[0] = 0.0
    scale = max(abs(F), float(np.max(np.abs(pb.static))) if pb.static.size else 0.0, fmax, 1e-12)
    return Evaluation(R, Bands(diag, lower, upper), dw, dF, None, None, scale)


def _evaluate_dense(pb: Problem, Q: Array, w: float, F: float, hill: bool) -> Evaluation:
    """:func:`evaluate_point` with the links' (Nt, Nt) sensitivities of laws with memory, and
    Hill's ``Kx``, ``Kv``: the Jacobian formed in full."""
    b = pb.basis
    nc, nd = b.n_coeff, pb.n_dof
    D2 = b.D @ b.D
    period = 2.0 * math.pi / w
    dl, xs, vs = link_samples(pb, Q, w)
    f, kxs, kvs = link_laws(pb, xs, vs, period)
    fc = f @ b.P.T                               # (N, nc)
    R = w * w * pb.m[:, None] * (Q @ D2.T)
    R[:, 0] -= pb.static
    R[pb.drive, 2] -= F
    o, i = pb.outer, pb.inner
    has = i >= 0
    R[o] += fc
    R[i[has]] -= fc[has]
    nu = nd * nc
    J = (w * w) * pb.mass_d2
    dw = 2.0 * w * pb.m[:, None] * (Q @ D2.T)
    vel = vs / w                                 # dv/dw of the samples
    Kx = np.zeros((nu, nu)) if hill else None
    Kv = np.zeros((nu, nu)) if hill else None
    if isinstance(kxs, np.ndarray) and isinstance(kvs, np.ndarray):
        kx, kv = kxs, kvs                        # (N, Nt) local slopes
        blocks = (kx @ b.PE + w * (kv @ b.PED)).reshape(-1, nc, nc)
        dfw = (kv * vel) @ b.P.T
        if Kx is not None and Kv is not None:
            _add_links(pb, Kx, (kx @ b.PE).reshape(-1, nc, nc))
            _add_links(pb, Kv, (kv @ b.PE).reshape(-1, nc, nc))
    else:
        kxl, kvl = list(kxs), list(kvs)
        blocks = np.array([coefficient_jacobian(b, kxl[j], kvl[j], w) for j in range(len(kxl))])
        dfw = np.array([b.P @ (kvl[j] * vel[j]) if kvl[j].ndim == 1 else b.P @ (kvl[j] @ vel[j])
                        for j in range(len(kvl))])
        if Kx is not None and Kv is not None:
            for j in range(len(kxl)):
                kx_, kv_ = kxl[j], kvl[j]
                jx = b.P @ (kx_[:, None] * b.E) if kx_.ndim == 1 else b.P @ kx_ @ b.E
                jv = b.P @ (kv_[:, None] * b.E) if kv_.ndim == 1 else b.P @ kv_ @ b.E
                _add_link(Kx, jx, int(i[j]), int(o[j]), nc)
                _add_link(Kv, jv, int(i[j]), int(o[j]), nc)
    _add_links(pb, J, blocks)
    dw[o] += dfw
    dw[i[has]] -= dfw[has]
    dw = dw.ravel()
    fmax = float(np.max(np.abs(f))) if f.size else 0.0
    dF = np.zeros(nu)
    dF[pb.drive * nc + 2] = -1.0
    R = R.ravel()
    if pb.free:
        R[0] = Q[0, 0] - pb.x_static[0]
        J[0] = 0.0
        J[0, 0] = 1.0
        dw[0] = 0.0
    scale = max(abs(F), float(np.max(np.abs(pb.static))) if pb.static.size else 0.0, fmax, 1e-12)
    ev = Evaluation(R, _bands_of(J, nd, nc), dw, dF, Kx, Kv, scale)
    ev.__dict__["J"] = J
    return ev


def _bands_of(J: Array, nd: int, nc: int) -> Bands:
    J4 = J.reshape(nd, nc, nd, nc)
    k = np.arange(nd)
    return Bands(J4[k, :, k, :].copy(), J4[k[1:], :, k[:-1], :].copy(),
                 J4[k[:-1], :, k[1:], :].copy())


def incidence(pb: Problem) -> Array:
    """Incidence (N, n_dof) of the links: +1 on the outer degree of freedom, -1 on the inner."""
    Bm = np.zeros((pb.boom.n_nodes, pb.n_dof))
    Bm[np.arange(pb.boom.n_nodes), pb.outer] = 1.0
    has = pb.inner >= 0
    Bm[np.flatnonzero(has), pb.inner[has]] = -1.0
    return Bm


def link_slopes(pb: Problem, Q: Array, w: float) -> tuple[list[Array], list[Array]]:
    """The links' slopes over the period: per link (Nt,) local slopes or (Nt, Nt) matrices."""
    _, xs, vs = link_samples(pb, Q, w)
    _, kxs, kvs = link_laws(pb, xs, vs, 2.0 * math.pi / w)
    return list(kxs), list(kvs)


def initial_guess(pb: Problem, w: float, F: float) -> Array:
    """The static state plus the first harmonic of the boom linearized about it (tangent)."""
    Q = np.zeros((pb.n_dof, pb.basis.n_coeff))
    Q[:, 0] = pb.x_static
    Z = pb.K_lin - w * w * np.diag(pb.m) + 1j * w * pb.C_lin
    f = np.zeros(pb.n_dof, complex)
    f[pb.drive] = -1j * F                          # F sin(wt) = Re(-i F e^{iwt})
    try:
        X = np.linalg.solve(Z, f)
    except np.linalg.LinAlgError:
        return Q
    Q[:, 1], Q[:, 2] = X.real, -X.imag             # Re(X e^{iwt}) = Xr cos - Xi sin
    if pb.free:
        Q[0, 0] = pb.x_static[0]
    return Q


@dataclass(frozen=True, eq=False)
class Solved:
    """A converged point: coefficients and the evaluation there."""

    Q: Array
    ev: Evaluation
    iterations: int


def newton(pb: Problem, Q0: Array, w: float, F: float, rtol: float = NEWTON_RTOL,
           max_iter: int = NEWTON_MAXITER) -> Solved:
    """Solve ``R(Q) = 0`` at fixed ``w``, ``F`` by Newton with a backtracking line search.

    Raises
    ------
    NumericalError
        No convergence (the message gives the residual reached), or a law that diverges.
    """
    Q = np.array(Q0, float)
    ev = evaluate_point(pb, Q, w, F)
    for it in range(max_iter + 1):
        r = float(np.max(np.abs(ev.R)))
        if r <= rtol * ev.scale:
            return Solved(Q, ev, it)
        if it == max_iter:
            break
        try:
            dq = ev.bands.factor().solve(-ev.R).reshape(Q.shape)
        except np.linalg.LinAlgError:
            raise NumericalError(f"harmonic balance at {w / (2 * math.pi):g} Hz: singular "
                                 "Jacobian") from None
        lam = 1.0
        for _ in range(12):
            try:
                trial = evaluate_point(pb, Q + lam * dq, w, F)
            except NumericalError:
                trial = None
            if trial is not None and float(np.max(np.abs(trial.R))) < (1 - 1e-4 * lam) * r:
                break
            lam *= 0.5
        else:
            trial = None
        if trial is None:
            break
        Q, ev = Q + lam * dq, trial
    raise NumericalError(f"harmonic balance did not converge at {w / (2 * math.pi):g} Hz, force "
                         f"{F:g} N (residual {float(np.max(np.abs(ev.R))):.3g} N of {ev.scale:.3g} N)")
