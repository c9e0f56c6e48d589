"""Figure kinds and the one entry point, :func:`make`, behind ``chaints plot``.

=========== ====================== ======================================
kind        inputs                 figure
=========== ====================== ======================================
sequence    one case file          unfolding sequence (paper Figs. 8, 9, 15)
kinematics  case files             tip kinematics (Figs. 10-13)
freefall    case files or dataset  fall against free fall (Fig. 16)
support     case files             support force ``|F_O|/(Mg)``, components
energy      one case file          energy ledger, stacked, dissipated work
phases      one case file          tip height and speed, phases, every event
wave        one case file          wave space-time map, front; the buckle
map         one sweep dataset      a metric over two swept keys
convergence one sweep dataset      a metric against n_elements
animate     one case file          GIF (or MP4 with ffmpeg) + poster PNG
fit         a fit's folder or its  the fit against the film, residuals,
            fit.nc                 the cost of every run
=========== ====================== ======================================

The default output is ``<first input stem>_<kind><suffix>`` next to the first
input; a folder given to ``fit`` (the output folder of ``chaints fit``) gets
``<folder>/fit.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import import_module
from pathlib import Path
from typing import Any

from ..errors import InputError
from . import io

#: kind -> (module, what the inputs must be: 'case', 'cases', 'dataset', 'any' or 'fit' (one
#: fit's output folder or its report), default suffix)
KINDS: dict[str, tuple[str, str, str]] = {
    "sequence": ("sequence", "case", ".png"),
    "kinematics": ("kinematics", "cases", ".png"),
    "freefall": ("freefall", "any", ".png"),
    "support": ("support", "cases", ".png"),
    "energy": ("energy", "case", ".png"),
    "phases": ("phases", "case", ".png"),
    "wave": ("wave", "case", ".png"),
    "map": ("maps", "dataset", ".png"),
    "convergence": ("maps", "dataset", ".png"),
    "animate": ("animate", "case", ".gif"),
    "fit": ("fit", "fit", ".png"),
}


def default_output(kind: str, inputs: Sequence[str | Path]) -> Path:
    """Where ``chaints plot`` writes without ``-o``.

    Parameters
    ----------
    kind
        A key of :data:`KINDS`.
    inputs
        The figure's inputs.

    Returns
    -------
    pathlib.Path
        ``<first input stem>_<kind><suffix>`` next to the first input; for a folder
        (``fit``'s input) ``<folder>/<kind><suffix>`` inside it.
    """
    first = Path(inputs[0])
    if KINDS[kind][1] == "fit" and first.is_dir():
        return first / f"{kind}{KINDS[kind][2]}"
    return first.with_name(f"{first.stem}_{kind}{KINDS[kind][2]}")


def make(
    kind: str,
    inputs: Sequence[str | Path],
    output: str | Path | None = None,
    labels: Sequence[str] | None = None,
    **options: Any,
) -> list[Path]:
    """Make the figure ``kind`` from ``inputs``; returns the files written.

    Parameters
    ----------
    kind
        A key of :data:`KINDS`: ``sequence``, ``kinematics``, ``freefall``, ``support``,
        ``energy``, ``phases``, ``wave``, ``map``, ``convergence``, ``animate`` or ``fit``.
    inputs
        Case files (``.h5``), one sweep dataset (``.nc``) or, for ``fit``, one fit's output
        folder or its ``fit.nc``, as the kind takes them (the table above).
    output
        The figure's file; default :func:`default_output`. Its suffix picks the format.
    labels
        One legend label per input (default: the case keys that differ between them,
        :func:`chaints.plot.io.case_labels`); for ``fit``, the figure's title.
    **options
        Keyword arguments of the kind's functions (see each module: ``times_ms``,
        ``zoom_ms``, ``metric``, ``x``, ``y``, ``select``, ...); None and unknown ones are
        ignored.

    Returns
    -------
    list of pathlib.Path
        The files written (``animate`` writes a poster PNG too).

    Raises
    ------
    chaints.errors.InputError
        An unknown kind, no or the wrong inputs (a missing file, a file of the wrong kind,
        too many), a dataset without what the figure needs, or a bad option value: one
        line each.
    """
    if kind not in KINDS:
        raise InputError(f"unknown plot kind '{kind}': choose one of {', '.join(KINDS)}")
    if not inputs:
        raise InputError(f"plot {kind}: no input files given")
    module_name, needs, _ = KINDS[kind]
    module = import_module(f".{module_name}", __package__)
    inputs = [Path(p) for p in inputs]
    out = Path(output) if output else default_output(kind, inputs)
    options = {k: v for k, v in options.items() if v is not None}
    if needs == "fit":
        if len(inputs) != 1:
            raise InputError(
                f"plot {kind}: takes one fit's output folder or its fit.nc, "
                f"got {len(inputs)} inputs"
            )
        if labels and len(labels) != 1:
            raise InputError(f"--label given {len(labels)} times for 1 input")
        title = labels[0] if labels else None
        return [module.plot(inputs[0], out, title=title, **options)]
    kinds = [io.kind_of(p) for p in inputs]  # raises for missing/unreadable files

    if needs in ("case", "dataset") and len(inputs) != 1:
        one = "case file" if needs == "case" else "sweep dataset"
        raise InputError(f"plot {kind}: takes one {one}, got {len(inputs)} inputs")
    if needs == "dataset" or (needs == "any" and kinds[0] == "dataset"):
        if len(inputs) != 1 or kinds[0] != "dataset":
            raise InputError(
                f"plot {kind}: needs one sweep dataset (.nc), got {inputs[0]} ({kinds[0]})"
                if len(inputs) == 1
                else f"plot {kind}: give either one sweep dataset or case files"
            )
        ds = io.load_dataset(inputs[0])
        fn = getattr(
            module,
            "plot_convergence"
            if kind == "convergence"
            else "plot_map"
            if kind == "map"
            else "plot_dataset",
        )
        written = fn(ds, out, source=inputs[0], **options)
    else:
        cases = io.load_cases(inputs, labels)
        if needs == "case":
            written = module.plot(cases[0], out, **options)
        else:
            written = module.plot(cases, out, **options)
    return list(written) if isinstance(written, (list, tuple)) else [written]
