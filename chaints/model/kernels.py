"""The discrete Hencky-type chain of Markou et al. (2023): forces, Jacobian, energies.

Pure numerics: positions ``X`` and velocities ``V`` of all NE + 1 nodes,
arrays of shape (NE + 1, 2), in; forces, 2x2 Jacobian blocks, energies out.
Nothing here knows about PETSc, files or which nodes are pinned: the callers
drop the rows and columns of pinned nodes.

The kernels are compiled with numba (no Python loop over beads at run time)
with numpy's error model: a degenerate state (two nodes on one point, as a
Newton iterate can make) gives NaN, which PETSc rejects, instead of raising.
Parameters travel as one float64 vector built by :func:`pack`; its slots are
the ``P_*`` constants below.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numba
import numpy as np

# Slots of the parameter vector.
(
    P_L0,
    P_KSO,
    P_KSC,
    P_GAP,
    P_C1,
    P_KD,
    P_VREF,
    P_CC,
    P_CD,
    P_N,
    P_EPS,
    P_CAIR,
    P_G,
    P_STIFF,
    P_OMREF,
) = range(15)
#: the length of the parameter vector
N_PARAMS = 15


def pack(params: Mapping[str, Any]) -> np.ndarray:
    """Parameter vector of the kernels from a mapping of the model's keys (docs/model.md).

    Parameters
    ----------
    params
        The model's keys, per element as the kernels use them (``Case.model_params()``);
        ``omega_ref`` defaults to 1 rad/s.

    Returns
    -------
    numpy.ndarray
        (:data:`N_PARAMS`,), float64, in the slots ``P_*``: the rest length
        l0 = length / n_elements first.
    """
    p = np.zeros(N_PARAMS)
    p[P_L0] = params["length"] / params["n_elements"]
    p[P_KSO] = params["k_c"]
    p[P_KSC] = params["k_contact"]
    p[P_GAP] = params["gap"]
    p[P_C1] = params["c1"]
    p[P_KD] = params["k_d"]
    p[P_VREF] = params["v_ref"]
    p[P_CC] = params["c_c"]
    p[P_CD] = params["c_d"]
    p[P_N] = params["n"]
    p[P_EPS] = params["eps"]
    p[P_CAIR] = params["c_air"]
    p[P_G] = params["g"]
    p[P_STIFF] = 1.0 if params["axial_law"] == "stiffening" else 0.0
    p[P_OMREF] = params.get("omega_ref", 1.0)
    return p


def lumped_masses(mass: float, ne: int) -> np.ndarray:
    """Nodal masses: M/NE inside, M/(2 NE) at both ends (docs/model.md, "Unknowns").

    Parameters
    ----------
    mass
        The chain's mass M, kg.
    ne
        The number of elements NE.

    Returns
    -------
    numpy.ndarray
        (NE+1,), kg; they sum to M.
    """
    m = np.full(ne + 1, mass / ne)
    m[0] = m[-1] = mass / (2 * ne)
    return m


# --------------------------------------------------------------------------
# Scalar constitutive laws (inlined into the kernels)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _spring(l, lref, stiffening):
    """Spring law s(l) and ds/dl: linear, or eq. 13's lambda - lambda^-2."""
    if stiffening:
        lam = l / lref
        return lref * (lam - 1.0 / (lam * lam)) / 3.0, (1.0 + 2.0 / (lam * lam * lam)) / 3.0
    return l - lref, 1.0


@numba.njit(cache=True, inline="always", error_model="numpy")
def _axial_elastic(l, p):
    """Elastic tension N_c(l) and dN_c/dl with smooth gap contact (eqs. 13-16)."""
    l0 = p[P_L0]
    gap = p[P_GAP]
    stiff = p[P_STIFF] != 0.0
    if gap == 0.0:
        s, ds = _spring(l, l0, stiff)
        return p[P_KSO] * s, p[P_KSO] * ds
    c1 = p[P_C1]
    # stretching past taut, l_t = l0
    st, dst = _spring(l, l0, stiff)
    tt = np.tanh(c1 * (l - l0) / gap)
    ht = 0.5 * (1.0 + tt)
    dht = 0.5 * c1 / gap * (1.0 - tt * tt)
    # pressing past contact, l_c = l0 - gap
    lc = l0 - gap
    sc, dsc = _spring(l, lc, stiff)
    tc = np.tanh(-c1 * (l - lc) / gap)
    hc = 0.5 * (1.0 + tc)
    dhc = -0.5 * c1 / gap * (1.0 - tc * tc)
    n = p[P_KSO] * st * ht + p[P_KSC] * sc * hc
    dn = p[P_KSO] * (dst * ht + st * dht) + p[P_KSC] * (dsc * hc + sc * dhc)
    return n, dn


@numba.njit(cache=True, inline="always", error_model="numpy")
def _power_law(z, n, eps):
    """Regularised |z|^n sign(z) of eq. 12/19: S_n(z) = z (z^2 + eps^2)^((n-1)/2), S_n'."""
    if n == 1.0:
        return z, 1.0
    r = z * z + eps * eps
    return z * r ** (0.5 * (n - 1.0)), r ** (0.5 * (n - 3.0)) * (n * z * z + eps * eps)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _axial_force(l, ldot, p):
    """Axial force N = N_c(l) + k_d S_n(ldot / v_ref) of an element (eqs. 10-16), tension > 0."""
    nc, _ = _axial_elastic(l, p)
    sd, _ = _power_law(ldot / p[P_VREF], p[P_N], p[P_EPS])
    return nc + p[P_KD] * sd


# --------------------------------------------------------------------------
# Geometry of one element and one bend (inlined into the kernels)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _element(X, V, e):
    """Element e = (e, e+1), eqs. 8-11: length l, tangent t, relative velocity w, ldot = t . w."""
    dx = X[e + 1, 0] - X[e, 0]
    dy = X[e + 1, 1] - X[e, 1]
    l = np.sqrt(dx * dx + dy * dy)
    tx, ty = dx / l, dy / l
    wx = V[e + 1, 0] - V[e, 0]
    wy = V[e + 1, 1] - V[e, 1]
    return l, tx, ty, wx, wy, tx * wx + ty * wy


@numba.njit(cache=True, inline="always", error_model="numpy")
def _bend(X, V, i):
    """Turn theta at node i (eq. 9), its gradients (docs/model.md) and rate thetadot (eq. 21).

    Returns theta, thetadot, the elements a = x_i - x_{i-1}, b = x_{i+1} - x_i,
    their squared lengths and dtheta/dx_{i-1} = perp(a)/|a|^2, dtheta/dx_{i+1} =
    perp(b)/|b|^2 (dtheta/dx_i is minus their sum).
    """
    ax = X[i, 0] - X[i - 1, 0]
    ay = X[i, 1] - X[i - 1, 1]
    bx = X[i + 1, 0] - X[i, 0]
    by = X[i + 1, 1] - X[i, 1]
    theta = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
    la2 = ax * ax + ay * ay
    lb2 = bx * bx + by * by
    gax, gay = -ay / la2, ax / la2
    gbx, gby = -by / lb2, bx / lb2
    thdot = (
        gax * (V[i - 1, 0] - V[i, 0])
        + gay * (V[i - 1, 1] - V[i, 1])
        + gbx * (V[i + 1, 0] - V[i, 0])
        + gby * (V[i + 1, 1] - V[i, 1])
    )
    return theta, thdot, ax, ay, bx, by, la2, lb2, gax, gay, gbx, gby


@numba.njit(cache=True, error_model="numpy")
def bend_angles(X, out):
    """Turn theta_i (eq. 9) of the interior nodes i = 1..NE-1 into ``out``.

    Parameters
    ----------
    X
        Node positions, (NE+1, 2), m.
    out
        (NE-1,), filled in place with the signed angles (rad) in (-pi, pi).
    """
    for i in range(1, X.shape[0] - 1):
        out[i - 1] = _bend(X, X, i)[0]


# --------------------------------------------------------------------------
# Forces


@numba.njit(cache=True, error_model="numpy")
def internal_forces(X, V, p, f):
    """Axial (eqs. 10-16) and bending (eqs. 17-22) nodal forces into ``f`` (overwritten).

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (NE+1, 2).
    p
        The packed parameters (:func:`pack`).
    f
        (NE+1, 2), overwritten with the forces, N.
    """
    ne = X.shape[0] - 1
    f[:] = 0.0
    for e in range(ne):
        l, tx, ty, _, _, ldot = _element(X, V, e)
        N = _axial_force(l, ldot, p)
        f[e, 0] += N * tx
        f[e, 1] += N * ty
        f[e + 1, 0] -= N * tx
        f[e + 1, 1] -= N * ty
    cc, cd, omref, nexp, eps = p[P_CC], p[P_CD], p[P_OMREF], p[P_N], p[P_EPS]
    for i in range(1, ne):
        theta, thdot, _, _, _, _, _, _, gax, gay, gbx, gby = _bend(X, V, i)
        gix, giy = -(gax + gbx), -(gay + gby)
        sd, _ = _power_law(thdot / omref, nexp, eps)
        M = 2.0 * cc * np.tan(0.5 * theta) + cd * sd
        f[i - 1, 0] -= M * gax
        f[i - 1, 1] -= M * gay
        f[i, 0] -= M * gix
        f[i, 1] -= M * giy
        f[i + 1, 0] -= M * gbx
        f[i + 1, 1] -= M * gby


@numba.njit(cache=True, error_model="numpy")
def total_forces(X, V, p, m, f):
    """All nodal forces f(x, v) of eq. 3: internal, gravity, quadratic air drag (eq. 5).

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (NE+1, 2).
    p
        The packed parameters (:func:`pack`).
    m
        The lumped masses (:func:`lumped_masses`), kg.
    f
        (NE+1, 2), overwritten with the forces, N.
    """
    internal_forces(X, V, p, f)
    g, cair = p[P_G], p[P_CAIR]
    for i in range(X.shape[0]):
        f[i, 1] -= m[i] * g
        if cair != 0.0:
            speed = np.sqrt(V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1])
            f[i, 0] -= cair * speed * V[i, 0]
            f[i, 1] -= cair * speed * V[i, 1]


# --------------------------------------------------------------------------
# Jacobian: a fixed list of 2x2 blocks (row node, column node)


def block_pattern(ne: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column nodes of the 2x2 blocks written by :func:`force_jacobian`.

    Order: 4 blocks per element (aa, ab, ba, bb), 9 per interior node for
    bending (rows i-1..i+1 by columns i-1..i+1), 1 per node for air drag.
    Blocks repeat; assembly sums them.

    Parameters
    ----------
    ne
        The number of elements NE.

    Returns
    -------
    tuple of numpy.ndarray
        Row nodes and column nodes, (:func:`n_blocks`,) each.
    """
    e = np.arange(ne)
    el_r = np.stack([e, e, e + 1, e + 1], axis=1).ravel()
    el_c = np.stack([e, e + 1, e, e + 1], axis=1).ravel()
    i = np.arange(1, ne)
    loc = np.array([-1, 0, 1])
    bd_r = (i[:, None, None] + loc[None, :, None] + 0 * loc[None, None, :]).ravel()
    bd_c = (i[:, None, None] + 0 * loc[None, :, None] + loc[None, None, :]).ravel()
    nodes = np.arange(ne + 1)
    return (np.concatenate([el_r, bd_r, nodes]), np.concatenate([el_c, bd_c, nodes]))


@numba.njit(cache=True, inline="always", error_model="numpy")
def _put(B, k, a00, a01, a10, a11):
    B[k, 0, 0] = a00
    B[k, 0, 1] = a01
    B[k, 1, 0] = a10
    B[k, 1, 1] = a11


@numba.njit(cache=True, error_model="numpy")
def force_jacobian(X, V, p, Kx, Kv):
    """Blocks df_j/dx_k into ``Kx`` and df_j/dv_k into ``Kv`` in :func:`block_pattern` order.

    Exact derivatives of :func:`total_forces` (gravity is constant), with the Hessian of
    theta for the bending terms.

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (NE+1, 2).
    p
        The packed parameters (:func:`pack`).
    Kx, Kv
        (:func:`n_blocks`, 2, 2), overwritten with the blocks.
    """
    ne = X.shape[0] - 1
    kd, vref, nexp, eps = p[P_KD], p[P_VREF], p[P_N], p[P_EPS]
    for e in range(ne):
        l, tx, ty, wx, wy, ldot = _element(X, V, e)
        nc, dnc = _axial_elastic(l, p)
        sd, dsd = _power_law(ldot / vref, nexp, eps)
        N = nc + kd * sd
        dnd = kd * dsd / vref
        # d(ldot)/dx_b = (I - t t^T) w / l
        pwx = (wx - ldot * tx) / l
        pwy = (wy - ldot * ty) / l
        gx = dnc * tx + dnd * pwx  # dN/dx_b
        gy = dnc * ty + dnd * pwy
        nl = N / l
        # K = df_b/dx_b = -(t g^T) - N (I - t t^T) / l
        k00 = -tx * gx - nl * (1.0 - tx * tx)
        k01 = -tx * gy + nl * tx * ty
        k10 = -ty * gx + nl * tx * ty
        k11 = -ty * gy - nl * (1.0 - ty * ty)
        # C = df_b/dv_b = -dN_d/dldot t t^T
        c00 = -dnd * tx * tx
        c01 = -dnd * tx * ty
        c11 = -dnd * ty * ty
        b = 4 * e
        _put(Kx, b, k00, k01, k10, k11)
        _put(Kx, b + 1, -k00, -k01, -k10, -k11)
        _put(Kx, b + 2, -k00, -k01, -k10, -k11)
        _put(Kx, b + 3, k00, k01, k10, k11)
        _put(Kv, b, c00, c01, c01, c11)
        _put(Kv, b + 1, -c00, -c01, -c01, -c11)
        _put(Kv, b + 2, -c00, -c01, -c01, -c11)
        _put(Kv, b + 3, c00, c01, c01, c11)

    cc, cd, omref = p[P_CC], p[P_CD], p[P_OMREF]
    g = np.empty((3, 2))
    H = np.empty((3, 3, 2, 2))
    dthd = np.empty((3, 2))
    dM = np.empty((3, 2))
    A = np.empty((2, 2))
    Bm = np.empty((2, 2))
    base = 4 * ne
    for i in range(1, ne):
        theta, thdot, ax, ay, bx, by, la2, lb2, g[0, 0], g[0, 1], g[2, 0], g[2, 1] = _bend(X, V, i)
        g[1, 0], g[1, 1] = -(g[0, 0] + g[2, 0]), -(g[0, 1] + g[2, 1])
        # A = d(perp(a)/|a|^2)/da, symmetric: the Hessian blocks of theta
        A[0, 0] = 2.0 * ax * ay / (la2 * la2)
        A[0, 1] = -1.0 / la2 + 2.0 * ay * ay / (la2 * la2)
        A[1, 0] = 1.0 / la2 - 2.0 * ax * ax / (la2 * la2)
        A[1, 1] = -2.0 * ax * ay / (la2 * la2)
        Bm[0, 0] = 2.0 * bx * by / (lb2 * lb2)
        Bm[0, 1] = -1.0 / lb2 + 2.0 * by * by / (lb2 * lb2)
        Bm[1, 0] = 1.0 / lb2 - 2.0 * bx * bx / (lb2 * lb2)
        Bm[1, 1] = -2.0 * bx * by / (lb2 * lb2)
        for r in range(2):
            for c in range(2):
                H[0, 0, r, c] = -A[r, c]
                H[0, 1, r, c] = A[r, c]
                H[0, 2, r, c] = 0.0
                H[1, 0, r, c] = A[r, c]
                H[1, 1, r, c] = Bm[r, c] - A[r, c]
                H[1, 2, r, c] = -Bm[r, c]
                H[2, 0, r, c] = 0.0
                H[2, 1, r, c] = -Bm[r, c]
                H[2, 2, r, c] = Bm[r, c]
        th2 = np.tan(0.5 * theta)
        M = 2.0 * cc * th2
        dmc = cc * (1.0 + th2 * th2)
        sd, dsd = _power_law(thdot / omref, nexp, eps)
        M += cd * sd
        dmd = cd * dsd / omref
        # d(thetadot)/dx_k = sum_j H_jk^T v_j
        for k in range(3):
            for c in range(2):
                s = 0.0
                for j in range(3):
                    s += H[j, k, 0, c] * V[i - 1 + j, 0] + H[j, k, 1, c] * V[i - 1 + j, 1]
                dthd[k, c] = s
                dM[k, c] = dmc * g[k, c] + dmd * s
        b = base + 9 * (i - 1)
        for j in range(3):
            for k in range(3):
                for r in range(2):
                    for c in range(2):
                        Kx[b, r, c] = -g[j, r] * dM[k, c] - M * H[j, k, r, c]
                        Kv[b, r, c] = -dmd * g[j, r] * g[k, c]
                b += 1

    cair = p[P_CAIR]
    b = base + 9 * (ne - 1)
    for i in range(ne + 1):
        _put(Kx, b + i, 0.0, 0.0, 0.0, 0.0)
        vx, vy = V[i, 0], V[i, 1]
        speed = np.sqrt(vx * vx + vy * vy)
        if cair == 0.0 or speed == 0.0:
            _put(Kv, b + i, 0.0, 0.0, 0.0, 0.0)
        else:
            # d(-c |v| v)/dv = -c (|v| I + v v^T / |v|)
            _put(
                Kv,
                b + i,
                -cair * (speed + vx * vx / speed),
                -cair * vx * vy / speed,
                -cair * vx * vy / speed,
                -cair * (speed + vy * vy / speed),
            )


def n_blocks(ne: int) -> int:
    """Length of the block list of :func:`force_jacobian`.

    Parameters
    ----------
    ne
        The number of elements NE.

    Returns
    -------
    int
        4 NE + 9 (NE - 1) + NE + 1.
    """
    return 4 * ne + 9 * (ne - 1) + ne + 1


# --------------------------------------------------------------------------
# Energies, dissipation, support force


@numba.njit(cache=True, error_model="numpy")
def dissipation_power(X, V, p):
    """Power dissipated by the dashpots (eqs. 12, 19) and air drag: >= 0.

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (NE+1, 2).
    p
        The packed parameters (:func:`pack`).

    Returns
    -------
    float
        The power, W.
    """
    ne = X.shape[0] - 1
    kd, vref, nexp, eps = p[P_KD], p[P_VREF], p[P_N], p[P_EPS]
    cd, omref, cair = p[P_CD], p[P_OMREF], p[P_CAIR]
    P = 0.0
    for e in range(ne):
        ldot = _element(X, V, e)[5]
        sd, _ = _power_law(ldot / vref, nexp, eps)
        P += kd * sd * ldot
    for i in range(1, ne):
        thdot = _bend(X, V, i)[1]
        sd, _ = _power_law(thdot / omref, nexp, eps)
        P += cd * sd * thdot
    if cair != 0.0:
        for i in range(ne + 1):
            s2 = V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1]
            P += cair * s2 * np.sqrt(s2)
    return P


# Gauss-Legendre panels for the gap-contact energy integral
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_PANEL = 2.0  # panel length in indicator widths gap/c1
_REACH = 20.0  # sech^2 is below 1e-17 beyond 20 indicator widths


@numba.njit(cache=True, inline="always", error_model="numpy")
def _spring_energy(l, lref, stiffening):
    """Antiderivative S of the spring law s, zero at l = lref."""
    if stiffening:
        lam = l / lref
        return lref * lref * (0.5 * lam * lam + 1.0 / lam - 1.5) / 3.0
    q = l - lref
    return 0.5 * q * q


@numba.njit(cache=True, error_model="numpy")
def _gap_term(l, lzero, lref, sign, width, stiff, gx, gw):
    """S(l) H(l) - S(lzero) H(lzero) - int_lzero^l S H' dx, H = (1 + tanh(sign (x - lref)/w))/2."""
    lo = min(max(min(l, lzero), lref - _REACH * width), lref + _REACH * width)
    hi = min(max(max(l, lzero), lref - _REACH * width), lref + _REACH * width)
    integral = 0.0
    if hi > lo:
        npan = int(np.ceil((hi - lo) / (_PANEL * width)))
        h = (hi - lo) / npan
        for k in range(npan):
            c = lo + (k + 0.5) * h
            for q in range(gx.size):
                x = c + 0.5 * h * gx[q]
                t = np.tanh(sign * (x - lref) / width)
                integral += (
                    gw[q]
                    * 0.5
                    * h
                    * _spring_energy(x, lref, stiff)
                    * 0.5
                    * sign
                    / width
                    * (1.0 - t * t)
                )
        if l < lzero:
            integral = -integral
    H1 = 0.5 * (1.0 + np.tanh(sign * (l - lref) / width))
    H0 = 0.5 * (1.0 + np.tanh(sign * (lzero - lref) / width))
    return _spring_energy(l, lref, stiff) * H1 - _spring_energy(lzero, lref, stiff) * H0 - integral


@numba.njit(cache=True, error_model="numpy")
def _axial_energy_flat(l, p, gx, gw, out):
    l0, gap, c1 = p[P_L0], p[P_GAP], p[P_C1]
    stiff = p[P_STIFF] != 0.0
    for k in range(l.size):
        if gap == 0.0:
            out[k] = p[P_KSO] * _spring_energy(l[k], l0, stiff)
        else:
            width = gap / c1
            out[k] = p[P_KSO] * _gap_term(l[k], l0, l0, 1.0, width, stiff, gx, gw) + p[
                P_KSC
            ] * _gap_term(l[k], l0, l0 - gap, -1.0, width, stiff, gx, gw)


def axial_energy(lengths: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Elastic energy U(l) = int N_c dl of each element (eqs. 13-16), any array shape.

    Without gap it is closed form. With gap, each term K s(l) H(z(l)) is
    integrated by parts, U = K [S H - int S H' dl] with S the closed-form
    antiderivative of s; H' is a sech^2 peak of width gap/c1, so the remainder
    is a Gauss-Legendre sum over panels of two widths across the peak. U is
    zero at the taut length l0, as without gap; just below l0 the smooth
    indicator still pulls the element taut, so the slack range is not flat
    and U there is positive (1.9e-3 J per element at l0 - gap/2 with Table 2's values).

    Parameters
    ----------
    lengths
        Element lengths, m, any shape.
    p
        The packed parameters (:func:`pack`).

    Returns
    -------
    numpy.ndarray
        The energies (J), of the shape of ``lengths``.
    """
    l = np.ascontiguousarray(lengths, dtype=float)
    out = np.empty(l.size)
    _axial_energy_flat(l.reshape(-1), p, _GL_X, _GL_W, out)
    return out.reshape(l.shape)


def energies(X: np.ndarray, V: np.ndarray, p: np.ndarray, m: np.ndarray) -> dict[str, np.ndarray]:
    """Kinetic, gravity, axial and bending energy of frames ``X``, ``V``.

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (..., NE+1, 2): one frame or many.
    p
        The packed parameters (:func:`pack`).
    m
        The lumped masses, kg.

    Returns
    -------
    dict of str to numpy.ndarray
        ``kinetic``, ``gravity``, ``axial`` and ``bending`` (J), of shape (...).
    """
    d = np.diff(X, axis=-2)
    lengths = np.linalg.norm(d, axis=-1)
    a, b = d[..., :-1, :], d[..., 1:, :]
    theta = np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], (a * b).sum(-1))
    return {
        "kinetic": 0.5 * (m * (V**2).sum(-1)).sum(-1),
        "gravity": p[P_G] * (m * X[..., 1]).sum(-1),
        "axial": axial_energy(lengths, p).sum(-1),
        # U_b = -4 c_c ln cos(theta/2), the potential of eq. 20
        "bending": (-4.0 * p[P_CC] * np.log(np.cos(0.5 * theta))).sum(-1),
    }


@numba.njit(cache=True, error_model="numpy")
def _tensions(X, V, p, out):
    for k in range(X.shape[0]):
        for e in range(X.shape[1] - 1):
            l, _, _, _, _, ldot = _element(X[k], V[k], e)
            out[k, e] = _axial_force(l, ldot, p)


def element_tension(X: np.ndarray, V: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Axial force N = N_c(l) + k_d S_n(ldot / v_ref) of every element (eqs. 10-16).

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (..., NE+1, 2).
    p
        The packed parameters (:func:`pack`).

    Returns
    -------
    numpy.ndarray
        (..., NE), N, tension positive.
    """
    X = np.asarray(X, dtype=float)
    flat_x = np.ascontiguousarray(X.reshape(-1, X.shape[-2], 2))
    flat_v = np.ascontiguousarray(np.asarray(V, dtype=float).reshape(flat_x.shape))
    out = np.empty((flat_x.shape[0], flat_x.shape[1] - 1))
    _tensions(flat_x, flat_v, p, out)
    return out.reshape(X.shape[:-2] + (X.shape[-2] - 1,))


def support_force(X: np.ndarray, V: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Force F_O the chain exerts on node O (element 0 and node 1's moment).

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (..., NE+1, 2).
    p
        The packed parameters (:func:`pack`).

    Returns
    -------
    numpy.ndarray
        (..., 2), N; its vertical part is negative (the chain pulls O down).
    """
    X = np.asarray(X, dtype=float)
    V = np.asarray(V, dtype=float)
    flat_x = X.reshape(-1, X.shape[-2], 2)
    flat_v = V.reshape(-1, V.shape[-2], 2)
    out = np.empty((flat_x.shape[0], 2))
    f3 = np.empty((3, 2))
    for k in range(flat_x.shape[0]):
        out[k] = support_force_frame(flat_x[k], flat_v[k], p, f3)
    return out.reshape(X.shape[:-2] + (2,))


@numba.njit(cache=True, error_model="numpy")
def support_force_frame(X, V, p, f3):
    """F_O of one state: only element 0 and node 1's moment act on node 0 (three nodes).

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (NE+1, 2).
    p
        The packed parameters (:func:`pack`).
    f3
        (3, 2) scratch.

    Returns
    -------
    tuple of float
        (F_Ox, F_Oy), N.
    """
    internal_forces(X[:3], V[:3], p, f3)
    return f3[0, 0], f3[0, 1]


@numba.njit(cache=True, error_model="numpy")
def tip_acceleration(X, V, p, m, f3):
    """Acceleration of the tip P from its forces (eq. 2): element NE-1, node NE-1's moment,
    gravity and drag, so the last three nodes suffice.

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (NE+1, 2).
    p
        The packed parameters (:func:`pack`).
    m
        The lumped masses, kg.
    f3
        (3, 2) scratch.

    Returns
    -------
    tuple of float
        (ax, ay), m/s².
    """
    n = X.shape[0]
    internal_forces(X[n - 3 :], V[n - 3 :], p, f3)
    vx, vy = V[n - 1, 0], V[n - 1, 1]
    drag = p[P_CAIR] * np.sqrt(vx * vx + vy * vy)
    mt = m[n - 1]
    return (f3[2, 0] - drag * vx) / mt, (f3[2, 1] - mt * p[P_G] - drag * vy) / mt
