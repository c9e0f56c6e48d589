"""A fit's report: one CF-1.10 netCDF-4 file of every run, the optimum and its uncertainty.

Dimensions ``evaluation`` (every model run, in order), ``t`` (the track's
frames in the window, film time), ``parameter`` and ``parameter_b`` (both
index the fitted parameters, in the fit file's order).

* per fitted parameter ``p``: ``p(evaluation)``, its value in each run, and
  the scalars ``p_fit`` (the optimum, with ``valid_min``/``valid_max`` the
  bounds) and ``p_sigma`` (its 1-sigma uncertainty), in ``p``'s units;
* ``u(evaluation, parameter)`` the runs in TAO's unit coordinates,
  ``cost``, ``status``, ``reason``, ``stage`` and ``wall_time`` per run;
* ``track_y``, ``model_y``, ``residual_y`` (and ``_x`` when the film has x)
  on ``t``; ``jacobian_y(parameter, t)`` the residuals' Jacobian at the
  optimum; ``covariance`` and ``correlation`` on (parameter, parameter_b);
  the coordinate ``parameter_name`` names the parameters of both.

Variables whose entries have the units of different parameters (the
Jacobian, the covariance) say so in ``units_note`` and list the units in
``parameter_units``. Its ``history`` is the fit's command on top of the lines of the
report it replaces (a rerun fit into the same folder). Written atomically, read by
``xr.open_dataset``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .._util.atomicfile import atomic_path
from .._util.provenance import history_line, prepend, python_call
from .._version import __version__
from ..schema.quantities import PARAMETERS
from ..store import casefile
from ..store.dataset import cf_encoding
from .runs import Evaluation, Solution
from .spec import OFFSET, FitSpec

#: what ``chaints fit`` writes into its output folder: this report, the best-fit case file
REPORT_FILE = "fit.nc"
BEST_FILE = "best.h5"
#: (units, long_name) of the fit's own parameter
OFFSET_ATTRS = ("s", "film time of the release (model t = 0)")


def parameter_units(name: str) -> tuple[str, str]:
    """(units, long_name) of a fitted parameter."""
    return OFFSET_ATTRS if name == OFFSET else PARAMETERS[name]


def write(
    path: str | Path,
    spec: FitSpec,
    history: Sequence[Evaluation],
    solution: Solution,
    *,
    petsc_args: Sequence[str] = (),
    versions: Mapping[str, str] | None = None,
    ranks: int = 1,
) -> Path:
    """Write the report of a finished fit (the module doc lists what it holds).

    Parameters
    ----------
    path
        The report file (:data:`REPORT_FILE` in the fit's output folder), written
        atomically.
    spec
        The fit.
    history
        Every model run of the fit, in order.
    solution
        Where it ended: the best run, the Jacobian, the covariance.
    petsc_args
        The command line's PETSc options.
    versions
        The software versions (:func:`chaints.solver.run.versions`), as attributes.
    ranks
        The MPI ranks the fit ran on, for the ``history`` line.

    Returns
    -------
    pathlib.Path
        ``path``. Its ``history`` is the command (``chaints fit ...``, or ``run_fit(...)``
        from Python) on top of the lines of the report it replaces.
    """
    names = list(spec.names)
    coords = {
        # names as an auxiliary coordinate: CF's coordinate variables are numeric
        "parameter_name": (
            "parameter",
            np.array(names, dtype=object),
            {"long_name": "fitted parameter (also the name of the second index, parameter_b)"},
        ),
        "t": ("t", spec.track.t, {"units": "s", "long_name": "film time"}),
        "evaluation": ("evaluation", np.arange(len(history)), {"long_name": "model run, in order"}),
    }
    variables = {
        **_parameters(spec, history, solution),
        **_runs(spec, history),
        **_at_the_solution(spec, solution),
    }
    attrs = {**_attributes(path, spec, history, solution, ranks, petsc_args), **(versions or {})}
    ds = xr.Dataset(variables, coords=coords, attrs=attrs)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=cf_encoding(ds))
    return Path(path)


#: a report's variables: name -> (dimensions, values, attributes)
_Variables = dict[str, tuple[Any, Any, dict[str, Any]]]


def _parameters(spec: FitSpec, history: Sequence[Evaluation], solution: Solution) -> _Variables:
    """Each fitted parameter in every run, at the best fit and its sigma."""
    v: _Variables = {}
    sigma = solution.sigma
    for i, (name, p) in enumerate(zip(spec.names, spec.parameters, strict=True)):
        u, long_name = parameter_units(name)
        v[name] = (
            "evaluation",
            np.array([e.values[name] for e in history]),
            {"units": u, "long_name": f"{long_name}, in each run"},
        )
        v[f"{name}_fit"] = (
            (),
            solution.best.values[name],
            {
                "units": u,
                "long_name": f"{long_name}, best fit",
                "valid_min": p.min,
                "valid_max": p.max,
                "scale": "log" if p.log else "linear",
                "ancillary_variables": f"{name}_sigma",
            },
        )
        v[f"{name}_sigma"] = (
            (),
            sigma[i],
            {"units": u, "long_name": f"{long_name}, 1-sigma uncertainty of the best fit"},
        )
    return v


def _runs(spec: FitSpec, history: Sequence[Evaluation]) -> _Variables:
    """Every run: where (unit coordinates), its cost, status, reason, stage and wall time."""
    k = len(spec.names)
    scale_note = "sigma" if spec.sigma is not None else "1 m"
    text = {
        "status": "run status: ok or failed",
        "reason": "why a run failed",
        "stage": "what asked for the run: design, tao, derivative or jacobian",
    }
    return {
        "u": (
            ("evaluation", "parameter"),
            np.array([e.u for e in history]).reshape(len(history), k),
            {
                "units": "1",
                "long_name": "unit coordinates of the run: the bounds mapped onto [0, 1] "
                "(log parameters linearly in log)",
            },
        ),
        "cost": (
            "evaluation",
            np.array([e.cost for e in history]),
            {
                "units": "1",
                "long_name": f"1/2 sum of squared residuals, residuals in units of {scale_note}",
            },
        ),
        **{
            name: (
                "evaluation",
                np.array([getattr(e, name) for e in history], dtype=object),
                {"long_name": long_name},
            )
            for name, long_name in text.items()
        },
        "wall_time": (
            "evaluation",
            np.array([e.wall for e in history]),
            {"units": "s", "long_name": "wall time of the run"},
        ),
    }


def _at_the_solution(spec: FitSpec, solution: Solution) -> _Variables:
    """The film, the model and their difference at the best fit, the Jacobian there,
    the parameters' covariance and correlation."""
    n_t = len(spec.track)
    residual = solution.best.residual * spec.scale
    film = {"y": spec.track.y, "x": spec.track.x}
    v: _Variables = {}
    for j, comp in enumerate(spec.track.components):
        part = slice(j * n_t, (j + 1) * n_t)
        v[f"track_{comp}"] = ("t", film[comp], {"units": "m", "long_name": f"tip {comp}, filmed"})
        v[f"model_{comp}"] = (
            "t",
            film[comp] + residual[part],
            {"units": "m", "long_name": f"tip {comp}, best-fit model"},
        )
        v[f"residual_{comp}"] = (
            "t",
            residual[part],
            {"units": "m", "long_name": f"tip {comp}, model minus film"},
        )
        v[f"jacobian_{comp}"] = (
            ("parameter", "t"),
            (solution.jacobian[part] * spec.scale).T,
            {
                "long_name": f"d residual_{comp} / d parameter at the best fit",
                "units_note": "m per unit of the parameter (parameter_units)",
            },
        )
    v["parameter_units"] = (
        "parameter",
        np.array([parameter_units(n)[0] for n in spec.names], dtype=object),
        {"long_name": "units of each fitted parameter"},
    )
    v["covariance"] = (
        ("parameter", "parameter_b"),
        solution.covariance,
        {
            "long_name": "covariance of the best-fit parameters (linearised, from the Jacobian)",
            "units_note": "entry (i, j) in the units of parameter i times those of parameter j",
        },
    )
    v["correlation"] = (
        ("parameter", "parameter_b"),
        solution.correlation,
        {"units": "1", "long_name": "correlation of the best-fit parameters"},
    )
    return v


def _attributes(
    path: str | Path,
    spec: FitSpec,
    history: Sequence[Evaluation],
    solution: Solution,
    ranks: int,
    petsc_args: Sequence[str],
) -> dict[str, Any]:
    """The report's global attributes (CF and ACDD; the fit's outcome and definition)."""
    notes = solution.notes
    return {
        "Conventions": "CF-1.10, ACDD-1.3",
        "title": f"{spec.title}: fit of the model to a filmed tip track",
        "summary": (
            f"Least-squares fit of {', '.join(spec.names)} of the falling folded chain "
            f"(discrete bead model of Markou et al. 2023) to the tip track "
            f"{spec.track.source}, with PETSc TAO ({solution.tao_type}); every model run, "
            "the best fit and its uncertainty"
        ),
        "keywords": "falling chain, folded chain, calibration, least squares, PETSc TAO",
        "date_created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "history": prepend(
            history_line(python_call("run_fit", spec), ranks=ranks),
            casefile.stored_history(path),
        ),
        "source": f"chaints {__version__}",
        "references": casefile.REFERENCES,
        "fit_status": solution.status,
        "fit_notes": "; ".join(notes) if notes else "none",
        "tao_type": solution.tao_type,
        "iterations": solution.iterations,
        "evaluations": len(history),
        "failed_evaluations": sum(e.status != "ok" for e in history),
        "best_cost": solution.best.cost,
        "best_evaluation": solution.best.index,
        "position_sigma": spec.sigma if spec.sigma is not None else "estimated from the residuals",
        "wall_time": solution.wall,
        "window": list(spec.window),
        "petsc_options": json.dumps(list(petsc_args)),
        "fit_definition": spec.definition_json(),
        "fit_file": spec.text,
    }
