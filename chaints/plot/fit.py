"""A fit's report (``chaints fit``): the best-fit model against the film, the misses, every run.

Input: the output folder of ``chaints fit`` (:data:`REPORT_FILE`, the report
of :mod:`chaints.calibration.report`, and :data:`BEST_FILE`, the best-fit case file)
or the report itself. Panels, top to bottom, against film time t [ms]:

* the filmed tip height y (small markers) and the best-fit model's
  (``track_y``, ``model_y``);
* the same for x when the film has x (``track_x``, ``model_x``);
* the residuals model minus film (``residual_y``, ``residual_x``) in mm, as
  dots, with their running mean over :func:`running_window` frames (the
  systematic misses the noise hides) and the band +-sigma when the fit was
  given its position noise (``position_sigma`` a number; not when it was
  estimated from the residuals);
* on its own axis, the cost ``1/2 |r|^2`` of every model run against its index
  (log scale), one marker and colour per stage (design, tao, derivative,
  jacobian), failed runs as red crosses at their cost (the cost of the
  :data:`chaints.calibration.fit.FAILED_MISS` residuals), the lowest cost so far as a
  grey step line and the best run ringed.

Above: the report's title, each fitted parameter as value +- 1-sigma in its
units, TAO's status. When the folder holds the best-fit case file, the
phases of its fall (:func:`chaints.plot.phases.phases`) are shaded as in the
other figures, moved onto film time: film t = model t + t_offset (the fitted
``t_offset_fit``, else the fixed ``t_offset`` of the attribute
``fit_definition``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..calibration.report import BEST_FILE, REPORT_FILE
from ..errors import InputError
from . import io, style
from .phases import phases

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: the variables the figure needs
NEEDED = ("parameter_name", "cost", "status", "stage", "track_y", "model_y", "residual_y")
#: stage -> (colour, marker) of its runs in the cost panel
STAGES = {
    "design": (style.COLORS[1], "o"),
    "tao": (style.COLORS[0], "s"),
    "derivative": (style.COLORS[3], "^"),
    "jacobian": (style.COLORS[4], "D"),
}
FAILED: dict[str, Any] = {
    "color": "#D00000",
    "marker": "x",
    "markersize": 7,
    "markeredgewidth": 1.6,
}
FILM: dict[str, Any] = {"color": "#555555", "marker": ".", "markersize": 3, "linestyle": "none"}
MODEL: dict[str, Any] = {"color": style.COLORS[1], "linewidth": 1.3, "zorder": 3}
BAND: dict[str, Any] = {"color": style.COLORS[5], "alpha": 0.25, "lw": 0, "zorder": 1}
RESIDUAL_COLORS = {"y": style.COLORS[0], "x": style.COLORS[2]}
#: symbols of the fit's own parameter (the model's are in :data:`chaints.plot.io.SYMBOLS`)
SYMBOLS = {**io.SYMBOLS, "t_offset": "$t_{offset}$"}


@dataclass
class FitData:
    """A fit's report, read whole, and the best-fit case file when it is next to it."""

    path: Path  # the report
    ds: Any  # xarray.Dataset
    best: io.CaseData | None = None
    best_note: str = ""  # why the phases are not shaded, when best.h5 is there

    def attr(self, name: str, default: Any = None) -> Any:
        return self.ds.attrs.get(name, default)

    @property
    def names(self) -> list[str]:
        """The fitted parameters, in the fit file's order."""
        return [str(n) for n in self.ds["parameter_name"].values]

    @property
    def components(self) -> list[str]:
        """The filmed coordinates: y, and x when the film has it."""
        return [c for c in ("y", "x") if f"model_{c}" in self.ds and f"track_{c}" in self.ds]

    @property
    def sigma(self) -> float | None:
        """The position noise the fit was given [m]; None when it was estimated."""
        value = self.attr("position_sigma")
        try:
            value = float(value)
        except (TypeError, ValueError):
            return None
        return value if math.isfinite(value) and value > 0 else None

    @property
    def t_offset(self) -> float:
        """The film's time of the release [s]: fitted, else the fit file's fixed value."""
        if "t_offset_fit" in self.ds:
            return float(self.ds["t_offset_fit"])
        try:
            return float(json.loads(self.attr("fit_definition", "{}")).get("t_offset", 0.0))
        except (TypeError, ValueError, AttributeError):
            return 0.0


def report_path(path: str | Path) -> Path:
    """The report of ``path``: ``path/fit.nc`` for a folder, else ``path``; InputError if absent."""
    path = Path(path)
    if path.is_dir():
        report = path / REPORT_FILE
        if not report.is_file():
            raise InputError(
                f"{path}: folder has no {REPORT_FILE}: plot fit needs the output folder of "
                f"chaints fit ({REPORT_FILE}, {BEST_FILE}) or its {REPORT_FILE}"
            )
        return report
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    return path


def load(path: str | Path) -> FitData:
    """Read a fit's report (``path``: its folder or the file) and the best-fit case file."""
    import xarray as xr

    report = report_path(path)
    if io.kind_of(report) != "dataset":
        raise InputError(
            f"{report}: is a case file; plot fit needs a fit's output folder or its {REPORT_FILE}"
        )
    try:
        with xr.open_dataset(report) as ds:
            ds = ds.load()
    except (OSError, ValueError) as err:
        raise InputError(
            f"{report}: cannot read the fit report: {str(err).splitlines()[0]}"
        ) from None
    missing = [v for v in NEEDED if v not in ds.variables]
    if missing:
        raise InputError(
            f"{report}: not a fit report (no variable {', '.join(repr(m) for m in missing)}): "
            "plot fit needs the fit.nc of chaints fit"
        )
    fit = FitData(report, ds)
    best = report.parent / BEST_FILE
    if best.is_file():
        try:
            fit.best = io.load_case(best)
        except InputError as err:
            fit.best_note = f"phases not shaded: {err}"
    return fit


# ---------------------------------------------------------------- text


def value_text(value: float, sigma: float) -> str:
    """'value ± sigma', sigma to 2 significant digits and value to the same place."""
    if not math.isfinite(value):
        return str(value)
    if not (math.isfinite(sigma) and sigma > 0):
        return f"{value:.4g} ± ?"
    e_s = math.floor(math.log10(sigma))
    e_v = math.floor(math.log10(abs(value))) if value else e_s
    if abs(e_v) >= 3:  # a common power of ten
        d = min(max(e_v - e_s + 1, 0), 6)
        m, s = value / 10.0**e_v, sigma / 10.0**e_v
        return f"({m:.{d}f} ± {s:.{d}f})·10$^{{{e_v}}}$"
    d = min(max(1 - e_s, 0), 6)
    return f"{value:.{d}f} ± {sigma:.{d}f}"


def parameter_text(fit: FitData, name: str) -> str:
    """'c_d = (7.91 ± 0.12)·10^-5 N m s' for a fitted parameter."""
    best = fit.ds.get(f"{name}_fit")
    if best is None:
        return f"{SYMBOLS.get(name, name)}: not in the report"
    sigma = fit.ds.get(f"{name}_sigma")
    s = float(sigma) if sigma is not None else math.nan
    units = io.units_text(str(best.attrs.get("units", "")))
    return f"{SYMBOLS.get(name, name)} = {value_text(float(best), s)}" + (
        f" {units}" if units else ""
    )


def header(fit: FitData, title: str | None = None) -> str:
    """The text above the figure: title, the parameters, the fit's status."""
    sigma = fit.sigma
    noise = (
        f"σ = {sigma * 1e3:.3g} mm"
        if sigma is not None
        else f"σ {fit.attr('position_sigma', 'not given')}"
    )
    n = fit.ds.sizes.get("evaluation", 0)
    failed = int(fit.attr("failed_evaluations", int(np.sum(fit.ds["status"].values != "ok"))))
    cost = fit.attr("best_cost")
    status = (
        f"{fit.attr('fit_status', '?')} (TAO {fit.attr('tao_type', '?')}), "
        f"{int(fit.attr('evaluations', n))} runs, {failed} failed"
        + (f", best cost {float(cost):.4g}" if cost is not None else "")
        + f"; {noise}"
    )
    params = ", ".join(parameter_text(fit, name) for name in fit.names)
    return "\n".join([title or str(fit.attr("title", fit.path.parent.name)), params, status])


# ---------------------------------------------------------------- panels


def running_window(frames: int) -> int:
    """Frames of the residuals' running mean: odd, about 2 % of the frames, at least 5;
    0 (none) for fewer than 30 frames."""
    if frames < 30:
        return 0
    w = max(5, frames // 50)
    return w + 1 - w % 2


def _shade(ax: Axes, fit: FitData, window: tuple[float, float], named: bool) -> None:
    """The best-fit run's phases on film time (ms), named at the top of ``ax`` if ``named``
    (the phases at least a tenth of the film's ``window``, ms, wide)."""
    if fit.best is None:
        return
    off = fit.t_offset
    lo, hi = window
    for name, a, b in phases(fit.best):
        a, b = (a + off) * 1e3, (b + off) * 1e3
        if name != "unfolding":
            ax.axvspan(a, b, color=style.PHASE_SHADES[name], lw=0, zorder=0)
        # named in the middle of its part inside the film's window, if it is wide enough
        a, b = max(a, lo), min(b, hi)
        if named and name in ("unfolding", "rebounding") and b - a > 0.1 * (hi - lo):
            ax.text(
                (a + b) / 2,
                0.98,
                name,
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="top",
                fontsize=8,
                color="#444444",
                clip_on=True,
            )


def _cost_panel(ax: Axes, fit: FitData) -> None:
    ds = fit.ds
    cost = np.asarray(ds["cost"].values, dtype=float)
    index = np.asarray(
        ds["evaluation"].values if "evaluation" in ds.coords else np.arange(cost.size)
    )
    ok = np.asarray(ds["status"].values == "ok")
    stage = np.asarray(ds["stage"].values).astype(str)
    if cost.size:
        low = np.fmin.accumulate(np.where(ok, cost, np.nan))
        ax.step(index, low, where="post", color="#999999", lw=1.0, label="lowest so far")
    for name in [*STAGES, *sorted(set(stage) - set(STAGES))]:
        pick = ok & (stage == name)
        if pick.any():
            color, marker = STAGES.get(name, (style.COLORS[5], "v"))
            ax.plot(
                index[pick], cost[pick], linestyle="none", marker=marker, markersize=4,
                color=color, label=name,
            )  # fmt: skip
    if (~ok).any():
        ax.plot(index[~ok], cost[~ok], linestyle="none", **FAILED, label="failed")
    best = fit.attr("best_evaluation")
    if best is not None and 0 <= int(best) < cost.size:
        b = int(best)
        ax.plot(
            index[b], cost[b], linestyle="none", marker="o", markersize=10,
            markerfacecolor="none", markeredgecolor="black", label="best",
        )  # fmt: skip
    ax.set_yscale("log")
    ax.set(xlabel="model run (evaluation)", ylabel="cost ½|r|²")
    if cost.size:
        ax.set_xlim(index[0] - 0.5, index[-1] + 0.5)
    shown = cost[np.isfinite(cost) & (cost > 0)]
    if shown.size:  # decades of room above the runs for the legend
        lo, hi = math.log10(shown.min()), math.log10(shown.max())
        span = max(hi - lo, 1.0)
        ax.set_ylim(10 ** (lo - 0.15 * span), 10 ** (hi + 0.75 * span))
    n = len(ax.get_legend_handles_labels()[1])
    ax.legend(loc="upper center", ncols=n if n <= 5 else (n + 1) // 2, fontsize=7.5)


def figure(fit: FitData, *, title: str | None = None, **_) -> Figure:
    """The panels of the module docstring."""
    import matplotlib.pyplot as plt

    ds = fit.ds
    ms = np.asarray(ds["t"].values, dtype=float) * 1e3
    comps = fit.components
    sigma = fit.sigma
    ratios = [3.0] * len(comps) + [2.2, 1.8]
    with style.figure_style():
        fig = plt.figure(figsize=(7.5, 2.0 + 1.75 * sum(ratios) / 2.2), constrained_layout=True)
        gs = fig.add_gridspec(len(ratios), 1, height_ratios=ratios)
        window = (float(ms[0]), float(ms[-1])) if ms.size else (0.0, 1.0)
        first = fig.add_subplot(gs[0])
        panels = [first] + [fig.add_subplot(gs[i], sharex=first) for i in range(1, len(comps) + 1)]
        ar = panels[-1]
        ac = fig.add_subplot(gs[-1])
        for i, (ax, comp) in enumerate(zip(panels, comps, strict=False)):
            what = "height $y$" if comp == "y" else "$x$"
            ax.plot(ms, ds[f"track_{comp}"].values, **FILM, label=f"filmed tip {comp}")
            ax.plot(ms, ds[f"model_{comp}"].values, **MODEL, label=f"best-fit model {comp}")
            ax.set_ylabel(f"tip {what} [m]")
            ax.legend(loc="lower left" if comp == "y" else "best")
            ax.tick_params(labelbottom=False)
            _shade(ax, fit, window, named=i == 0)
        w = running_window(ms.size)
        for comp in comps:
            r = np.asarray(ds[f"residual_{comp}"].values, dtype=float) * 1e3
            rms = math.sqrt(float(np.nanmean(r**2))) if np.isfinite(r).any() else math.nan
            color = RESIDUAL_COLORS[comp]
            ar.plot(
                ms, r, **{**FILM, "color": color, "markersize": 2},
                alpha=0.5, label=f"{comp}: rms {rms:.3g} mm",
            )  # fmt: skip
            if w:
                mean = np.convolve(r, np.ones(w) / w, mode="valid")
                ar.plot(
                    ms[w // 2 : w // 2 + mean.size], mean, color=color, lw=1.4,
                    linestyle="-" if comp == "y" else "--", label=f"{comp}: mean of {w} frames",
                )  # fmt: skip
        if sigma is not None:
            ar.axhspan(-sigma * 1e3, sigma * 1e3, **BAND, label=f"±σ ({sigma * 1e3:.3g} mm)")
        ar.axhline(0.0, color="black", lw=0.6, zorder=2)
        # symmetric about 0, with room above for the legend
        big = [np.nanmax(np.abs(ds[f"residual_{c}"].values)) * 1e3 for c in comps]
        lim = max([b for b in big if np.isfinite(b)] + [(sigma or 0.0) * 1e3]) or 1.0
        ar.set_ylim(-1.08 * lim, 1.75 * lim)
        _shade(ar, fit, window, named=False)
        ar.set(xlabel="film time $t$ [ms]", ylabel="model − film [mm]")
        ar.legend(loc="upper left", ncols=3)
        first.set_xlim(*window)
        _cost_panel(ac, fit)
        notes = [fit.best_note] if fit.best_note else []
        if fit.best is not None:
            notes.append(
                f"shaded: the best-fit run's phases (whipping dark, rebounding light), "
                f"t_offset = {fit.t_offset * 1e3:.4g} ms"
            )
        fig.suptitle(header(fit, title), fontsize=9)
        if notes:
            fig.supxlabel("\n".join(notes), fontsize=8)
    return fig


def plot(path: str | Path, output: str | Path, *, title: str | None = None, **options) -> Path:
    """Read the fit at ``path`` (its folder or its report) and write :func:`figure`."""
    return style.save(figure(load(path), title=title, **options), output)
