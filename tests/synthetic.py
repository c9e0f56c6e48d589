"""Synthetic inputs for the figure tests: case files and sweep datasets whose content is a formula.

No PETSc: the files are written with :func:`chaints.store.casefile.write` (and the
dataset with :func:`chaints.store.dataset.build`) from :class:`Motion`, an analytic
fall whose every plotted value a test can compute exactly:

* the tip P stays at x = d_o and falls as y = -L (3 s^2 - 2 s^3), s = t / T,
  a cubic: ahead of free fall at first (y'' = -6 L / T^2, about 4 g), lowest
  at t_fall = T (y = -L, y' = 0), then rising (the rebound); its fastest
  point is t_vmax = T / 2. Savitzky-Golay of order >= 3 differentiates it
  exactly. T = :func:`fall_ratio` times t_ff;
* the solver's tip acceleration is y'' plus a whip of ``whip`` g (a Gaussian
  of 1.5 frames at t_fall), so it differs from the filtered one;
* the solver's tip velocity is (vx, y') with vx = -q (6 L / T) max(s - 1/2, 0),
  q = :data:`TURN` (the positions do not follow vx). The speed still peaks at
  T / 2 (q < 1/2), and the velocity points 45 degrees below horizontal
  (|vx| = |y'|) at t_whip_start = T (1 - q + sqrt(1 + q^2)) / 2 and 45 degrees
  above at t_whip_end = T (1 + q + sqrt(1 + q^2)) / 2: whip_duration = q T.
  y' > 0 for all t > T (the cubic rises for ever), so the rebound apex is
  never reached: t_rebound_apex, rebound_height NaN, and the notes say so;
* the NE + 1 nodes are evenly spaced along the polyline O = (0, 0) ->
  (0, y_f) -> (d_o, y_f) -> P with the fold at y_f = (y_P - L) / 2, whose
  length L + d_o is constant: node i is (NE - i) l from the tip along it,
  l = (L + d_o) / NE. Node velocities are the exact time derivatives: 0 on
  O's strand, (y', y') / 2 along the bottom, (0, y') on the falling strand;
* the falling strand stays straight, so nothing buckles; the buckling metrics
  are set: t_buckling = T / 4, buckling_position = 0.2 L, buckling_amplitude
  = 5 mm, buckling_wavelength = 0.3 L;
* the element tension is the hanging chain's, N_e = mu g (NE - e - 1/2) l
  (mu = M / L; element e joins nodes e and e + 1), at every frame;
* the wave front runs up from 0.1 L at t_whip_start at c = :data:`WAVE_SPEED`,
  s_f = 0.1 L + c (t - t_whip_start) (NaN before, and past O): wave_speed = c;
  wave_speed_tension = the mean over the frames of the whip window of
  sqrt(N / mu) of the front's element, sqrt(g (floor(s_f / l) + 1/2) l);
* the support force is F_O = -(0.3, 1) M g (0.5 + A exp(-((t - T)/w)^2)):
  |F_O| / (M g) = sqrt(1.09) (0.5 + A), peak at T (A = :func:`tension_peak`);
* the energies close to a known error: released -Delta U_g = R, E_k = 0.6 R,
  Delta U_a, Delta U_b small, W_d = R - E_k - Delta(U_a + U_b) + closure,
  closure = 1e-4 M g L sin(pi t / t_end).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from chaints.schema.case import Case
from chaints.schema.quantities import METRICS
from chaints.schema.study import Study, StudyFile
from chaints.store import casefile
from chaints.store.dataset import build
from chaints.store.folder import case_attrs, case_path
from chaints.store.ledger import LedgerWriter

#: small, fast cases: 10 elements, 200 frames per second, 0.55 s (T is about 0.5 s)
BASE = {"n_elements": 10, "fps": 200.0, "t_end": 0.55}
CONTINUUM = 0.84721
FORCE_DIRECTION = np.array([-0.3, -1.0])  # F_O / |F_O|, up to the norm sqrt(1.09)
TURN = 0.04  # q: the whip lasts q T
WAVE_SPEED = 10.0  # m/s, the wave front's


def fall_ratio(case: Case) -> float:
    """t_fall / t_ff of the synthetic case: the continuum's plus 0.5 / NE, moved by n and d_o."""
    return CONTINUUM + 0.5 / case.n_elements + 0.04 * (case.n - 1.0) + 0.3 * (case.opening - 0.045)


def tension_peak(case: Case) -> float:
    """A in |F_O| / (M g) = sqrt(1.09) (0.5 + A exp(...))."""
    return 20.0 + 10.0 * case.n + 100.0 * case.opening


class Motion:
    """The analytic fall of ``case`` (module docstring); arrays at any times ``t``.

    ``tension_scale`` multiplies the peak-force metrics only (``tension_max``, ...),
    so that they can disagree with the frames.
    """

    def __init__(self, case: Case, *, whip: float = 300.0, tension_scale: float = 1.0) -> None:
        self.case = case
        self.L, self.g, self.M, self.d_o = case.length, case.g, case.mass, case.opening
        self.t_ff = case.free_fall_time
        self.T = fall_ratio(case) * self.t_ff
        self.time = case.frame_times()
        self.whip = whip
        self.peak = math.sqrt(1.09) * (0.5 + tension_peak(case))  # |F_O| / (M g) at T
        self.tension_scale = tension_scale
        self.digest = ""  # the sha256 of the case file written (write_case)

    # -- the tip
    def tip_y(self, t):
        s = np.asarray(t) / self.T
        return -self.L * (3 * s**2 - 2 * s**3)

    def tip_v(self, t):
        s = np.asarray(t) / self.T
        return -6 * self.L * (s - s**2) / self.T

    def tip_a(self, t):
        s = np.asarray(t) / self.T
        return -6 * self.L * (1 - 2 * s) / self.T**2

    def solver_a(self, t):
        w = 1.5 / self.case.fps
        return self.tip_a(t) + self.whip * self.g * np.exp(-(((np.asarray(t) - self.T) / w) ** 2))

    def solver_vx(self, t):
        """The solver's horizontal tip velocity, which turns the velocity through the whip."""
        s = np.asarray(t) / self.T
        return -TURN * 6 * self.L * np.maximum(s - 0.5, 0.0) / self.T

    @property
    def t_whip_start(self) -> float:
        return self.T * (1 - TURN + math.hypot(1, TURN)) / 2

    @property
    def t_whip_end(self) -> float:
        return self.T * (1 + TURN + math.hypot(1, TURN)) / 2

    # -- the chain
    def nodes(self, t) -> np.ndarray:
        """(frame, node, [x, y]): NE + 1 nodes evenly spaced along O -> fold -> P."""
        out = []
        for yp in np.atleast_1d(self.tip_y(t)):
            yf = (yp - self.L) / 2
            corners = np.array([[0.0, 0.0], [0.0, yf], [self.d_o, yf], [self.d_o, yp]])
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(corners, axis=0).T))])
            s = np.linspace(0.0, arc[-1], self.case.n_elements + 1)
            out.append(np.stack([np.interp(s, arc, corners[:, k]) for k in (0, 1)], axis=1))
        return np.array(out)

    @property
    def spacing(self) -> float:
        """l, the arc length between nodes (the polyline is L + d_o long at every frame)."""
        return (self.L + self.d_o) / self.case.n_elements

    def node_velocities(self, t) -> np.ndarray:
        """(frame, node, [vx, vy]): d/dt of :meth:`nodes`, segment by segment."""
        s = np.arange(self.case.n_elements + 1) * self.spacing  # arc from O
        out = []
        for yp, v in zip(np.atleast_1d(self.tip_y(t)), np.atleast_1d(self.tip_v(t)), strict=True):
            depth = (self.L - yp) / 2  # |y_f|, the fold's depth, moving at -v / 2
            bottom = (s >= depth) & (s < depth + self.d_o)
            falling = s >= depth + self.d_o
            vel = np.zeros((s.size, 2))
            vel[bottom] = v / 2
            vel[falling, 1] = v
            out.append(vel)
        return np.array(out)

    def tension(self, t) -> np.ndarray:
        """N [N], (frame, element): the hanging chain's, mu g times the arc below the element."""
        ne = self.case.n_elements
        arc = (ne - np.arange(ne) - 0.5) * self.spacing
        return np.broadcast_to(self.M / self.L * self.g * arc, (np.size(t), ne)).copy()

    # -- the wave
    def front(self, t) -> np.ndarray:
        """s_f [m], the wave front's arc length from the tip: NaN before t_whip_start, past O."""
        t = np.asarray(t, dtype=float)
        s = 0.1 * self.L + WAVE_SPEED * (t - self.t_whip_start)
        return np.where((t >= self.t_whip_start) & (s <= self.L + self.d_o), s, math.nan)

    def front_speed(self) -> float:
        """sqrt(N / mu) of the front's element, averaged over the frames of the whip window."""
        t = self.time[(self.time >= self.t_whip_start) & (self.time <= self.t_whip_end)]
        n = np.floor(self.front(t) / self.spacing)  # whole elements between tip and front
        return float(np.mean(np.sqrt(self.g * (n + 0.5) * self.spacing)))

    # -- the support
    def force(self, t) -> np.ndarray:
        """F_O [N], (frame, [x, y])."""
        w = 4.0 / self.case.fps
        mag = 0.5 + tension_peak(self.case) * np.exp(-(((np.asarray(t) - self.T) / w) ** 2))
        return self.M * self.g * mag[:, None] * FORCE_DIRECTION

    # -- the energy ledger
    def energies(self, t) -> dict[str, np.ndarray]:
        """Layout name -> energy [J] (``energy/...``)."""
        t = np.asarray(t)
        mgl = self.M * self.g * self.L
        r = 0.4 * mgl * (t / self.case.t_end) ** 2
        ug = -0.5 * mgl - r
        ua = 2e-3 - 0.02 * mgl * t / self.case.t_end
        ub = 1e-3 + 0.01 * mgl * (t / self.case.t_end) ** 2
        ek = 0.6 * r
        wd = r - ek - ((ua - ua[0]) + (ub - ub[0])) + self.closure(t)
        return {
            "energy/kinetic": ek,
            "energy/gravity": ug,
            "energy/axial": ua,
            "energy/bending": ub,
            "energy/dissipated": wd,
        }

    def closure(self, t):
        """E(t) + W_d(t) - E(0) [J]."""
        return 1e-4 * self.M * self.g * self.L * np.sin(math.pi * np.asarray(t) / self.case.t_end)

    # -- what a case file holds
    def arrays(self) -> dict[str, np.ndarray]:
        t = self.time
        y, v = self.tip_y(t), self.tip_v(t)
        zero = np.zeros_like(t)
        return {
            "t": t,
            "nodes/position": self.nodes(t),
            "tip/position": np.stack([zero + self.d_o, y], axis=1),
            "nodes/velocity": self.node_velocities(t),
            "tip/velocity": np.stack([self.solver_vx(t), v], axis=1),
            "tip/acceleration": np.stack([zero, self.solver_a(t)], axis=1),
            "support/force": self.force(t),
            "elements/tension": self.tension(t),
            "wave/front": self.front(t),
            **self.energies(t),
        }

    def notes(self) -> list[str]:
        """The case file's notes: the rebound apex is never reached."""
        return [
            f"the rebound apex was not reached by t = {self.time[-1]:.6g} s: "
            "t_rebound_apex, rebound_height NaN"
        ]

    def metrics(self) -> dict[str, float]:
        """Every metric of :data:`chaints.schema.quantities.METRICS`, from the formulas."""
        T, L, mg = self.T, self.L, self.M * self.g
        t = self.time
        before = t <= T
        e = self.energies(np.array([0.0, T, self.case.t_end]))
        released = -(e["energy/gravity"] - e["energy/gravity"][0])
        f_max = self.peak * mg * self.tension_scale
        out = {
            "t_fall": T,
            "fall_ratio": T / self.t_ff,
            "y_tip_min": -L,
            "v_tip_max": 1.5 * L / T,
            "t_vmax": T / 2,
            "a_tip_max": self.whip * self.g + 6 * L / T**2,
            "t_amax": T,
            "tension_max": f_max,
            "t_tension_max": T,
            "tension_ratio": f_max / mg,
            "fx_max": 0.3 * f_max / math.sqrt(1.09),
            "t_fx_max": T,
            "fy_max": f_max / math.sqrt(1.09),
            "t_fy_max": T,
            "t_whip_start": self.t_whip_start,
            "t_whip_end": self.t_whip_end,
            "whip_duration": TURN * T,
            "lead_over_free_fall": float(
                np.max(-0.5 * self.g * t[before] ** 2 - self.tip_y(t[before])) / L
            ),
            "t_rebound_apex": math.nan,
            "rebound_height": math.nan,
            "t_buckling": T / 4,
            "buckling_position": 0.2 * L,
            "buckling_amplitude": 5e-3,
            "buckling_wavelength": 0.3 * L,
            "wave_speed": WAVE_SPEED,
            "wave_speed_tension": self.front_speed(),
            "dissipated_fraction": float(e["energy/dissipated"][1] / released[1]),
            "energy_error": float(np.max(np.abs(self.closure(t))) / released[2]),
        }
        assert set(out) == set(METRICS)
        return out


SOLVER = {
    "steps": 100,
    "rejected_steps": 1,
    "snes_iterations": 200,
    "ksp_iterations": 200,
    "function_evals": 300,
    "jacobian_evals": 200,
    "wall_time": 0.5,
    "ts_type": "bdf",
}


def write_case(
    path: str | Path,
    case: Case,
    *,
    status: str = "ok",
    reason: str = "",
    metrics: dict[str, float] | None = None,
    extra_attrs: dict[str, Any] | None = None,
    whip: float = 300.0,
    tension_scale: float = 1.0,
) -> Motion:
    """Write the case file of ``Motion(case, whip=..., tension_scale=...)``; ``metrics``
    override its own (by name)."""
    m = Motion(case, whip=whip, tension_scale=tension_scale)
    m.digest = casefile.write(
        path,
        params=case.resolved(),
        arrays=m.arrays(),
        metrics={**m.metrics(), **(metrics or {})},
        solver={**SOLVER, "t_reached": float(m.time[-1])},
        status=status,
        reason=reason,
        extra_attrs=extra_attrs,
        notes=m.notes(),
    ).digest
    return m


def case_file(
    path: str | Path,
    *,
    metrics: dict[str, float] | None = None,
    whip: float = 300.0,
    tension_scale: float = 1.0,
    **keys: Any,
) -> Motion:
    """A standalone case file (no study): :data:`BASE` with the case ``keys``."""
    return write_case(
        path, Case(**{**BASE, **keys}), metrics=metrics, whip=whip, tension_scale=tension_scale
    )


def sweep(
    folder: str | Path,
    sweep_keys: dict[str, list],
    *,
    base: dict | None = None,
    name: str = "synth",
    combine: str = "product",
    failed: tuple[int, ...] = (),
    missing: tuple[int, ...] = (),
    records: bool = False,
) -> tuple[Study, Path]:
    """A study over ``sweep_keys`` (on :data:`BASE` + ``base``) with synthetic case files,
    and its dataset. Cases by flat index: ``failed`` ones get status "failed" (their
    metrics stay finite), ``missing`` ones no file. With ``records`` each file also gets
    its ledger record, with its digest, as a sweep's rank writes it."""
    data = {"base": {**BASE, **(base or {})}, "sweep": sweep_keys, "combine": combine}
    study = StudyFile.parse(
        data, base_dir=folder, name=name, text=f"synthetic study {name}\n"
    ).expand()
    study.output.mkdir(parents=True, exist_ok=True)
    ledger = LedgerWriter(study.output / "records", {"chaints_version": "synthetic"})
    for sc in study.cases:
        if sc.index in missing:
            continue
        bad = sc.index in failed
        status, reason = ("failed", "max_steps 5 reached") if bad else ("ok", "")
        path = case_path(study, sc)
        m = write_case(
            path, sc.case, status=status, reason=reason, extra_attrs=case_attrs(study, sc)
        )
        if records:
            solver = {**SOLVER, "t_reached": float(m.time[-1])}
            series = casefile.series(m.arrays())
            ledger.add(sc.hash, path, status, reason, m.metrics(), solver, series, m.digest)
    ledger.flush()
    return study, build(study, history="synthetic")
