"""Sweep maps and convergence from a sweep dataset (netCDF, ``chaints sweep``).

``map_figure`` (written by ``plot_map``): a metric (default ``fall_ratio``)
over two swept keys, as a heat map (``cividis``, lightness-monotonic, each
cell labelled with its value; the axes are the swept values in order, so
uneven grids are drawn as even cells) or as lines (one line per value of
the second key). With one swept key it is a single line. Other swept keys
must be fixed with ``select`` (KEY=VALUE, nearest value). Cases whose
``status`` is not "ok" are hatched and labelled with their status. For a
``zip`` or sampled study (one ``case`` dimension) the metric is drawn
against ``x``: a line when ``x`` runs monotonically along the cases (a zip
of ranges), else points (a sample); with ``y`` too, the cases are points
over (``x``, ``y``) coloured by the metric, those whose status is not "ok"
grey crosses.

``convergence_figure`` (written by ``plot_convergence``): a metric against
``n_elements`` (log axis), one line per value of one other swept key; right
panel: the distance to a reference on log-log axes. The reference is
``reference`` if given, else the continuum value 0.84721 (Calkin & March)
when the metric is ``fall_ratio`` and the dataset is dissipation-free and
gap-free (k_d = c_d = gap = 0 and c_air = 0; docs/model.md, 'Physics
checks'), else the finest-NE value of each line (and that point is left
out of the right panel).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from . import io, style
from .freefall import CONTINUUM_FALL_RATIO

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_METRIC = "fall_ratio"


def _values(da) -> np.ndarray:
    return np.asarray(da.values, dtype=float)


def _fmt(v: float) -> str:
    return "–" if not np.isfinite(v) else f"{v:#.3g}".rstrip(".")


def _scalar(v):
    v = np.asarray(v).item()
    return float(v) if isinstance(v, float) else v


def _coord_text(ds, key: str, v: Any) -> str:
    return f"{v:g}" if isinstance(v, (float, int, np.floating, np.integer)) else str(v)


def _metric(ds, metric: str, source) -> Any:
    if metric not in ds.data_vars:
        raise InputError(
            f"{source}: dataset has no variable '{metric}' (metrics: "
            f"{', '.join(k for k in ds.data_vars if k in io.METRICS) or 'none'})"
        )
    return ds[metric]


def _status_mask(ds, da):
    if "status" in ds.data_vars:
        st = ds["status"].broadcast_like(da)
        return np.asarray(st.values).astype(str) != "ok", np.asarray(st.values).astype(str)
    return np.zeros(da.shape, dtype=bool), np.full(da.shape, "ok")


def map_figure(
    ds,
    *,
    source="dataset",
    metric: str = DEFAULT_METRIC,
    x_key: str | None = None,
    y_key: str | None = None,
    style_: str | None = None,
    select: dict | None = None,
    **kw,
) -> Figure:
    """``metric`` over the swept keys ``x_key`` (and ``y_key``), per the module docstring."""
    import matplotlib.pyplot as plt

    kind = kw.get("style") or style_ or "heatmap"
    ds = io.select(ds, select, source)
    da = _metric(ds, metric, source)
    dims = io.swept_dims(da)
    if dims == ["case"]:
        return _case_figure(ds, da, source, metric, x_key, y_key)
    for key in (x_key, y_key):
        if key is not None and key not in dims:
            raise InputError(
                f"{source}: '{key}' is not a swept dimension of '{metric}' "
                f"(swept: {', '.join(dims) or 'none'})"
            )
    if not dims:
        raise InputError(f"{source}: '{metric}' has no swept dimension left to plot")
    rest = [d for d in dims if d not in (x_key, y_key)]
    x_key = x_key or rest.pop(0)
    if len(dims) >= 2:
        y_key = y_key or rest.pop(0)
    if rest:
        raise InputError(
            f"{source}: '{metric}' is swept over {', '.join(dims)}: fix "
            f"{', '.join(rest)} with --select KEY=VALUE"
        )
    units = io.units_text(da.attrs.get("units", io.METRICS.get(metric, ("", ""))[0]))
    mlabel = io.axis_label(ds, metric)
    with style.figure_style():
        if y_key is None:  # one swept key: a line
            fig, ax = plt.subplots(figsize=(5.5, 3.8), constrained_layout=True)
            x = ds[x_key].values
            ax.plot(x, _values(da), marker="o", **style.series(0))
            ax.set(xlabel=io.axis_label(ds, x_key), ylabel=mlabel)
            _mark_continuum_line(ax, ds, metric)
        elif kind == "lines":
            fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
            z = da.transpose(y_key, x_key)
            x = ds[x_key].values
            for k, yv in enumerate(ds[y_key].values):
                ax.plot(
                    x,
                    _values(z.isel({y_key: k})),
                    marker=style.MARKERS[k % 7],
                    markerfacecolor="white",
                    label=io.format_value(y_key, _scalar(yv)),
                    **style.series(k),
                )
            ax.set(xlabel=io.axis_label(ds, x_key), ylabel=mlabel)
            _mark_continuum_line(ax, ds, metric)
            ax.legend(fontsize=8)
        else:
            z = da.transpose(y_key, x_key)
            vals = _values(z)
            bad, status = _status_mask(ds, z)
            nx, ny = vals.shape[1], vals.shape[0]
            fig, ax = plt.subplots(
                figsize=(max(4.5, 0.75 * nx + 2.6), max(3.2, 0.5 * ny + 1.8)),
                constrained_layout=True,
            )
            masked = np.ma.masked_invalid(np.where(bad, np.nan, vals))
            im = ax.imshow(
                masked, origin="lower", aspect="auto", cmap=style.CMAP, interpolation="nearest"
            )
            cb = fig.colorbar(im, ax=ax)
            cb.set_label(mlabel)
            lo, hi = (
                (np.nanmin(masked.filled(np.nan)), np.nanmax(masked.filled(np.nan)))
                if masked.count()
                else (0, 1)
            )
            for j in range(ny):
                for i in range(nx):
                    if bad[j, i]:
                        ax.add_patch(
                            plt.Rectangle(
                                (i - 0.5, j - 0.5),
                                1,
                                1,
                                facecolor="white",
                                edgecolor="#555555",
                                hatch="xx",
                                lw=0.5,
                            )
                        )
                        ax.text(i, j, status[j, i], ha="center", va="center", fontsize=7)
                    elif nx * ny <= 200:
                        v = vals[j, i]
                        light = hi > lo and (v - lo) / (hi - lo) > 0.55
                        ax.text(
                            i,
                            j,
                            _fmt(v),
                            ha="center",
                            va="center",
                            fontsize=7.5,
                            color="black" if light else "white",
                        )
            ax.set_xticks(range(nx), [_coord_text(ds, x_key, v) for v in ds[x_key].values])
            ax.set_yticks(range(ny), [_coord_text(ds, y_key, v) for v in ds[y_key].values])
            if nx > 8:
                ax.tick_params(axis="x", labelrotation=60)
            ax.set(xlabel=io.axis_label(ds, x_key), ylabel=io.axis_label(ds, y_key))
            ax.grid(False)
        ax.set_title(
            f"{io.SHORT.get(metric, metric)}"
            + (f" [{units}]" if units else "")
            + f" — {Path(str(source)).name}"
        )
    return fig


def plot_map(ds, output: str | Path, **options) -> Path:
    """Write :func:`map_figure` to ``output``."""
    return style.save(map_figure(ds, **options), output)


def _case_figure(ds, da, source, metric, x_key, y_key) -> Figure:
    """``metric`` of a study with one ``case`` dimension, per the module docstring."""
    import matplotlib.pyplot as plt

    keys = [str(c) for c in ds.coords if c != "case" and ds[c].dims == ("case",)]
    x_key = x_key or (keys[0] if keys else "case")
    for k in (x_key, y_key):
        if k is not None and k not in (*keys, "case"):
            raise InputError(
                f"{source}: study has no coordinate '{k}' along 'case' (has: {', '.join(keys)})"
            )
    x = ds[x_key].values
    with style.figure_style():
        fig, ax = plt.subplots(figsize=(5.5, 3.8), constrained_layout=True)
        if y_key is None:
            step = np.diff(x.astype(float)) if x.dtype.kind in "fiu" else np.ones(1)
            look = style.series(0)
            if not ((step > 0).all() or (step < 0).all()):  # a sample: points only
                look["linestyle"] = "none"
            ax.plot(x, _values(da), marker="o", **look)
            ax.set_ylabel(io.axis_label(ds, metric))
        else:
            bad, status = _status_mask(ds, da)
            y, z = ds[y_key].values, _values(da)
            ok = ~bad & np.isfinite(z)  # an ok case without this metric is left out
            points = ax.scatter(x[ok], y[ok], c=z[ok], cmap=style.CMAP, s=28, edgecolors="none")
            fig.colorbar(points, ax=ax).set_label(io.axis_label(ds, metric))
            if bad.any():
                label = ", ".join(sorted(set(status[bad])))
                ax.scatter(x[bad], y[bad], marker="x", color="#777777", label=label)
                ax.legend(fontsize=8)
            ax.set_ylabel(io.axis_label(ds, y_key))
        ax.set(xlabel=io.axis_label(ds, x_key), title=f"{metric} — {Path(str(source)).name}")
    return fig


def continuum_applies(ds, metric: str) -> bool:
    """True when the Calkin & March value is the limit of ``metric`` for this dataset."""
    if metric != "fall_ratio":
        return False
    for key in ("k_d", "c_d", "gap", "c_air"):
        v = io.param_float(ds, key)
        if v is None or v != 0.0:
            return False
    return True


def _mark_continuum_line(ax, ds, metric: str) -> None:
    if continuum_applies(ds, metric):
        ax.axhline(
            CONTINUUM_FALL_RATIO,
            color="#555555",
            linestyle=(0, (2, 2)),
            linewidth=1.0,
            label=f"continuum (Calkin & March) {CONTINUUM_FALL_RATIO}",
        )


def convergence_figure(
    ds,
    *,
    source="dataset",
    metric: str = DEFAULT_METRIC,
    y_key: str | None = None,
    reference: float | None = None,
    select: dict | None = None,
    **_,
) -> Figure:
    """``metric`` against ``n_elements`` and its distance to the reference (module docstring)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    ds = io.select(ds, select, source)
    da = _metric(ds, metric, source)
    dims = io.swept_dims(da)
    if "n_elements" not in dims:
        raise InputError(
            f"{source}: dataset has no 'n_elements' dimension (swept: "
            f"{', '.join(dims) or 'none'}); convergence needs a sweep over n_elements"
        )
    others = [d for d in dims if d != "n_elements"]
    if y_key is not None and y_key not in others:
        raise InputError(
            f"{source}: '{y_key}' is not a swept dimension besides n_elements "
            f"(have: {', '.join(others) or 'none'})"
        )
    line_key = y_key or (others[0] if others else None)
    rest = [d for d in others if d != line_key]
    if rest:
        raise InputError(
            f"{source}: '{metric}' is also swept over {', '.join(rest)}: fix them "
            f"with --select KEY=VALUE"
        )
    ne = _values(ds["n_elements"])
    order = np.argsort(ne)
    ne = ne[order]
    z = da.transpose(*(["n_elements"] + ([line_key] if line_key else [])))
    lines = (
        [(None, _values(z)[order])]
        if line_key is None
        else [(v, _values(z.isel({line_key: k}))[order]) for k, v in enumerate(ds[line_key].values)]
    )
    ref_fixed = reference
    ref_name = "reference"
    if ref_fixed is None and continuum_applies(ds, metric):
        ref_fixed, ref_name = CONTINUUM_FALL_RATIO, "continuum (Calkin & March)"
    mlabel = io.axis_label(ds, metric)
    with style.figure_style():
        fig, (ax, ae) = plt.subplots(1, 2, figsize=(8.5, 3.8), constrained_layout=True)
        for k, (v, y) in enumerate(lines):
            lab = "" if line_key is None else io.format_value(line_key, _scalar(v))
            s = style.series(k)
            ax.plot(
                ne,
                y,
                marker=style.MARKERS[k % 7],
                markerfacecolor="white",
                label=lab or metric,
                **s,
            )
            ok = np.isfinite(y)
            if ref_fixed is not None:
                err, xs = np.abs(y - ref_fixed), ne
            elif ok.any():
                finest = np.flatnonzero(ok)[-1]
                err, xs = np.abs(y[:finest] - y[finest]), ne[:finest]
            else:
                continue
            pos = np.isfinite(err) & (err > 0)
            if pos.any():
                ae.plot(
                    xs[pos], err[pos], marker=style.MARKERS[k % 7], markerfacecolor="white", **s
                )
        if ref_fixed is not None:
            ax.axhline(
                ref_fixed,
                color="#555555",
                linestyle=(0, (2, 2)),
                linewidth=1.0,
                label=f"{ref_name} {ref_fixed:.5g}",
            )
        ax.set_xscale("log")
        ax.set(
            xlabel="number of elements NE [–]",
            ylabel=mlabel,
            title=f"(a) {io.SHORT.get(metric, metric)} against NE",
        )
        ae.set_xscale("log")
        ae.set_yscale("log")
        units = io.units_text(da.attrs.get("units", ""))
        ae.set(
            xlabel="number of elements NE [–]",
            ylabel=f"|{metric} − "
            + ("reference|" if ref_fixed is not None else "finest NE|")
            + (f" [{units}]" if units else " [–]"),
            title="(b) distance to " + (ref_name if ref_fixed is not None else "the finest NE"),
        )
        for a in (ax, ae):
            a.set_xticks(ne, [f"{int(v)}" for v in ne])
            a.xaxis.set_minor_locator(NullLocator())
            a.set_xlim(ne[0] / 1.15, ne[-1] * 1.15)
        ax.legend(fontsize=8)
    return fig


def plot_convergence(ds, output: str | Path, **options) -> Path:
    """Write :func:`convergence_figure` to ``output``."""
    return style.save(convergence_figure(ds, **options), output)
