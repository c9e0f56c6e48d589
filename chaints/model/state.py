"""The TS state vector of the free chain and the compiled kernels that read it.

Unknowns are interleaved node by node, ``u = [x, y, vx, vy]`` for nodes
1..NE (node 0 is O, pinned at the origin), so every node's four unknowns
are adjacent and the Jacobian of paper eqs. 6-7 is banded (half-bandwidth
11). This module knows the layout and nothing of PETSc: the TS problem
(:mod:`chaints.solver.problem`) hands its arrays to these kernels, and the run's
recorder and events (:mod:`chaints.solver.recorder`, :mod:`chaints.solver.events`)
observe states through a :class:`ChainState`.
"""

from __future__ import annotations

import numba
import numpy as np

from ..schema.case import Case
from . import kernels


@numba.njit(cache=True, error_model="numpy")
def unpack(u, X, V):
    """Positions and velocities of nodes 1..NE from ``u`` into ``X``, ``V``.

    Parameters
    ----------
    u
        The state vector, (4 NE,), node-interleaved.
    X, V
        (NE+1, 2) arrays, filled in place from row 1 on (row 0 is O's, left as it is).
    """
    for i in range(X.shape[0] - 1):
        X[i + 1, 0], X[i + 1, 1] = u[4 * i], u[4 * i + 1]
        V[i + 1, 0], V[i + 1, 1] = u[4 * i + 2], u[4 * i + 3]


@numba.njit(cache=True, error_model="numpy")
def residual(u, udot, p, m, X, V, f, F):
    """The TS residual F = [xdot - v ; m vdot - f(x, v)] (eqs. 6-7), node-interleaved.

    Parameters
    ----------
    u, udot
        The state and its time derivative, (4 NE,).
    p, m
        The packed parameters (:func:`chaints.model.kernels.pack`) and the lumped masses.
    X, V, f
        (NE+1, 2) scratch arrays: nodes, velocities and forces.
    F
        (4 NE,) output, filled in place.
    """
    unpack(u, X, V)
    kernels.total_forces(X, V, p, m, f)
    for i in range(X.shape[0] - 1):
        for c in range(2):
            F[4 * i + c] = udot[4 * i + c] - V[i + 1, c]
            F[4 * i + 2 + c] = m[i + 1] * udot[4 * i + 2 + c] - f[i + 1, c]


@numba.njit(cache=True, error_model="numpy")
def jacobian_values(u, shift, p, m, X, V, Kx, Kv, coo):
    """Values of dF/du + shift dF/dudot in :func:`coo_pattern` order.

    Parameters
    ----------
    u
        The state, (4 NE,).
    shift
        TS's shift (the derivative of udot with respect to u).
    p, m
        The packed parameters and the lumped masses.
    X, V
        (NE+1, 2) scratch arrays.
    Kx, Kv
        Views into the head of ``coo``, (blocks, 2, 2) each: the force blocks df/dx and
        df/dv (:func:`chaints.model.kernels.force_jacobian`), negated in place.
    coo
        The values, filled in place.
    """
    unpack(u, X, V)
    kernels.force_jacobian(X, V, p, Kx, Kv)
    nk = 8 * Kx.shape[0]
    ne = X.shape[0] - 1
    for k in range(nk):
        coo[k] = -coo[k]
    for k in range(2 * ne):
        coo[nk + k] = shift  # dxdot/dx
        coo[nk + 2 * ne + k] = -1.0  # -dv/dv in the x rows
        coo[nk + 4 * ne + k] = shift * m[1 + k // 2]  # m dvdot/dv


def is_velocity(size: int) -> np.ndarray:
    """Which of the ``size`` unknowns are velocities (``vx``, ``vy`` of each node).

    Parameters
    ----------
    size
        The length of the state vector, 4 NE.

    Returns
    -------
    numpy.ndarray
        Booleans, (size,).
    """
    return np.arange(size) % 4 >= 2


def coo_pattern(ne: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the Jacobian's COO entries; -1 (ignored by PETSc) for pinned node 0.

    Order: the -df/dx blocks, the -df/dv blocks (:func:`chaints.model.kernels.block_pattern`),
    then diag(shift) and -I in the x rows and shift m in the v rows.

    Parameters
    ----------
    ne
        The number of elements NE.

    Returns
    -------
    tuple of numpy.ndarray
        Row and column indices, as :func:`jacobian_values` fills the values.
    """
    br, bc = kernels.block_pattern(ne)
    keep = ((br > 0) & (bc > 0))[:, None]
    r = np.array([0, 0, 1, 1])
    c = np.array([0, 1, 0, 1])
    rows = np.where(keep, 4 * (br[:, None] - 1) + 2 + r, -1).ravel()  # v-rows of the row node
    cx = np.where(keep, 4 * (bc[:, None] - 1) + c, -1).ravel()  # x-columns
    cv = np.where(keep, 4 * (bc[:, None] - 1) + 2 + c, -1).ravel()  # v-columns
    xi = (4 * np.arange(ne)[:, None] + np.array([0, 1])).ravel()
    vi = xi + 2
    return (np.concatenate([rows, rows, xi, xi, vi]), np.concatenate([cx, cv, xi, vi, vi]))


@numba.njit(cache=True, error_model="numpy")
def _observe(u, p, m, X, V, f3):
    unpack(u, X, V)
    ax, ay = kernels.tip_acceleration(X, V, p, m, f3)
    fx, fy = kernels.support_force_frame(X, V, p, f3)
    n = X.shape[0] - 1
    return (
        np.sqrt(ax * ax + ay * ay),
        np.sqrt(V[n, 0] ** 2 + V[n, 1] ** 2),
        np.sqrt(fx * fx + fy * fy),
        abs(fx),
        abs(fy),
    )


@numba.njit(cache=True, error_model="numpy")
def _power(u, p, X, V):
    unpack(u, X, V)
    return kernels.dissipation_power(X, V, p)


@numba.njit(cache=True, error_model="numpy")
def _bend_angles(u, X, V, out):
    unpack(u, X, V)
    kernels.bend_angles(X, out)


class ChainState:
    """The chain of one case seen through its state vector: parameters, masses, scratch nodes.

    Parameters
    ----------
    case : chaints.schema.case.Case
        The case; its per-element values (``Case.model_params()``) are packed.

    Attributes
    ----------
    ne : int
        The number of elements NE.
    p : numpy.ndarray
        The packed parameters (:func:`chaints.model.kernels.pack`).
    m : numpy.ndarray
        The lumped masses, (NE+1,).
    X, V : numpy.ndarray
        Scratch nodes and velocities, (NE+1, 2), overwritten by every call that unpacks.
    """

    def __init__(self, case: Case) -> None:
        self.ne = ne = case.n_elements
        self.p = kernels.pack(case.model_params())
        self.m = kernels.lumped_masses(case.mass, ne)
        self.X = np.zeros((ne + 1, 2))
        self.V = np.zeros((ne + 1, 2))
        self._f3 = np.zeros((3, 2))
        self._theta = np.zeros(ne - 1)

    @property
    def size(self) -> int:
        """The length of the state vector, 4 NE."""
        return 4 * self.ne

    def pack(self, X: np.ndarray, V: np.ndarray) -> np.ndarray:
        """The state vector of nodes ``X``, ``V`` (NE+1, 2); node 0's values are dropped.

        Parameters
        ----------
        X, V
            Node positions (m) and velocities (m/s), (NE+1, 2).

        Returns
        -------
        numpy.ndarray
            The state, (4 NE,), node-interleaved.
        """
        y = np.empty((self.ne, 4))
        y[:, :2] = X[1:]
        y[:, 2:] = V[1:]
        return y.ravel()

    def nodes(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(X, V) of ``u``, in scratch arrays overwritten by the next call: copy to keep.

        Parameters
        ----------
        u
            A state, (4 NE,).

        Returns
        -------
        tuple of numpy.ndarray
            :attr:`X` and :attr:`V`, (NE+1, 2) each, O at the origin.
        """
        unpack(u, self.X, self.V)
        return self.X, self.V

    def frames(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Node positions and velocities of many states, O at the origin.

        Parameters
        ----------
        U
            States, (F, 4 NE).

        Returns
        -------
        tuple of numpy.ndarray
            Positions (m) and velocities (m/s), (F, NE+1, 2) each, new arrays.
        """
        Uf = np.asarray(U).reshape(-1, self.ne, 4)
        X = np.zeros((Uf.shape[0], self.ne + 1, 2))
        V = np.zeros_like(X)
        X[:, 1:] = Uf[:, :, :2]
        V[:, 1:] = Uf[:, :, 2:]
        return X, V

    def tip_acceleration(self, X: np.ndarray, V: np.ndarray) -> tuple[float, float]:
        """Acceleration of the tip P from the model forces (eq. 2).

        Parameters
        ----------
        X, V
            Node positions (m) and velocities (m/s), (NE+1, 2).

        Returns
        -------
        tuple of float
            (ax, ay), m/s².
        """
        return kernels.tip_acceleration(X, V, self.p, self.m, self._f3)

    def observe(self, u: np.ndarray) -> tuple[float, float, float, float, float]:
        """The magnitudes the recorder tracks the peaks of, in the state ``u``.

        Parameters
        ----------
        u
            A state, (4 NE,).

        Returns
        -------
        tuple of float
            ``|a_tip|`` (m/s²), ``|v_tip|`` (m/s), ``|F_O|``, ``|F_Ox|`` and ``|F_Oy|``
            (N).
        """
        return _observe(u, self.p, self.m, self.X, self.V, self._f3)

    def bend_angles(self, u: np.ndarray) -> np.ndarray:
        """Turn theta (eq. 9) of each interior node in ``u``, in scratch overwritten next call.

        Parameters
        ----------
        u
            A state, (4 NE,).

        Returns
        -------
        numpy.ndarray
            theta (rad) of nodes 1 ... NE-1, (NE-1,).
        """
        _bend_angles(u, self.X, self.V, self._theta)
        return self._theta

    def power(self, u: np.ndarray) -> float:
        """Power dissipated by the dashpots and drag in the state ``u`` (eqs. 12, 19).

        Parameters
        ----------
        u
            A state, (4 NE,).

        Returns
        -------
        float
            The power, W (never negative).
        """
        return _power(u, self.p, self.X, self.V)


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel a run uses, on a 3-element chain.

    A sweep calls it on rank 0 first and on the other ranks after a barrier,
    so that ranks never write and map the same cache files at once.
    """
    chain = ChainState(Case(n_elements=3, opening=0.5 * Case().length))
    u = np.zeros(chain.size)
    u[0::4] = np.arange(1, 4) * 0.1
    f = np.zeros_like(chain.X)
    residual(u, u, chain.p, chain.m, chain.X, chain.V, f, np.zeros(chain.size))
    nb = kernels.n_blocks(chain.ne)
    coo = np.zeros(8 * nb + 6 * chain.ne)
    jacobian_values(
        u,
        1.0,
        chain.p,
        chain.m,
        chain.X,
        chain.V,
        coo[: 4 * nb].reshape(nb, 2, 2),
        coo[4 * nb : 8 * nb].reshape(nb, 2, 2),
        coo,
    )
    chain.observe(u)
    chain.power(u)
    chain.bend_angles(u)
    kernels.energies(chain.X, chain.V, chain.p, chain.m)
    kernels.support_force(chain.X, chain.V, chain.p)
    kernels.element_tension(chain.X, chain.V, chain.p)
