"""The study schema: a base case, swept keys, how they combine; expanded into cases.

A study file (YAML) is a mapping::

    title: free text (optional)
    base: {opening: 0.045, t_end: 0.7}   # a case mapping, or the path of a case file
    sweep:                               # case key -> values
      n: [0, 0.5, 1]                     #   a list, or
      opening: {start: 0.01, stop: 0.9, num: 12}             # linspace, or
      k_d: {start: 1e5, stop: 1e7, num: 5, log: true}        # geomspace
    combine: product                     # (default) or zip
    output: n_sweep                      # folder (default: next to the study, named after it)
    metadata: {license: CC-BY-4.0}       # ACDD attributes of the dataset (optional, text)
    max_cases: 1000000                   # (default) refuse a study of more cases than this

or, instead of ``sweep`` (and without ``combine``), a sampled design::

    sample:
      method: lhs                        # lhs, sobol, halton (scipy.stats.qmc) or random
      n: 64                              # number of cases (sobol: a power of 2)
      seed: 1                            # required: the same seed gives the same cases
      scramble: true                     # (default; lhs, sobol and halton only)
      ranges:                            # numeric case key -> {min, max[, log]}
        opening: {min: 0.01, max: 0.5}
        c_d: {min: 1.0e-5, max: 1.0e-3, log: true}   # uniform in log
        n_elements: {min: 8, max: 200, log: true}    # an integer key: rounded

A sample expands like ``combine: zip``: one case per point, one ``case``
dimension (:func:`sample_values`).

Relative paths (``base`` as a file, ``output``) are taken from the study
file's folder. Everything is validated before anything runs: every error is
one :class:`~chaints.schema.case.InputError` line naming the key, the value and
what is allowed. Each expanded case is a validated :class:`~chaints.schema.case.Case`.

A case is named by a hash of its resolved parameters (:func:`case_hash`),
so its file ``case-<12 hex>.h5`` does not depend on the study it came from
nor on its position in the sweep. PETSc command-line options are solver
options, not parameters, and are not part of the hash.
"""

from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import NoneType, UnionType
from typing import Any, Literal, Union, get_args, get_origin

import numpy as np

from .._util.yamlfile import read_yaml, read_yaml_text
from ..errors import InputError
from .case import Case, make_case

STUDY_KEYS = ("title", "base", "sweep", "sample", "combine", "output", "metadata", "max_cases")
#: most cases a study may expand into unless its file raises ``max_cases:``; checked before
#: anything is expanded (a 10^7-case product took minutes and gigabytes to expand)
MAX_CASES = 10**6
#: ACDD 1.3 global attributes a study may give its dataset (``metadata:``); the dataset
#: sets title, history, source, references, comment and date_created itself
METADATA_KEYS = (
    "summary",
    "keywords",
    "keywords_vocabulary",
    "license",
    "acknowledgment",
    "creator_name",
    "creator_email",
    "creator_url",
    "creator_type",
    "creator_institution",
    "institution",
    "project",
    "program",
    "contributor_name",
    "contributor_role",
    "publisher_name",
    "publisher_email",
    "publisher_url",
    "publisher_type",
    "publisher_institution",
    "id",
    "naming_authority",
    "product_version",
    "processing_level",
)
COMBINE = ("product", "zip")
RANGE_KEYS = ("start", "stop", "num", "log")
NOT_SWEEPABLE = ("petsc",)
SAMPLE_KEYS = ("method", "n", "seed", "scramble", "ranges")
SAMPLE_METHODS = ("lhs", "sobol", "halton", "random")
SAMPLE_RANGE_KEYS = ("min", "max", "log")
#: significant digits of a sampled float value (the case hashes then do not hang on the
#: last bits of exp and log on one machine or another)
SAMPLE_DIGITS = 12


def case_json(case: Case) -> str:
    """Canonical JSON of ``case.resolved()``: sorted keys, no spaces, exact floats."""
    return json.dumps(case.resolved(), sort_keys=True, separators=(",", ":"))


def case_hash(case: Case) -> str:
    """First 12 hex digits of the sha256 of :func:`case_json`."""
    return hashlib.sha256(case_json(case).encode()).hexdigest()[:12]


def estimated_cost(case: Case) -> float:
    """Relative cost of a case, for "most expensive first" and for slices.

    A simple model fitted by eye to measured runs: the work grows like
    NE^1.5 (more, stiffer modes: more steps, each O(NE)), linearly with the
    simulated time (``t_end``, or about 0.95 t_ff + ``stop_after_fall`` when
    the run stops after the fall), and Coulomb-like dissipation (n near 0)
    makes the system much stiffer: exp(3 (1 - n)^2), i.e. about 20 times
    n = 1 at n = 0 (measured on studies/n_sweep.yaml, NE = 100: n = 1, 0.75,
    0.5, 0.25, 0 took about 8, 11, 12, 50, 150 s). In seconds: times
    :func:`seconds_per_cost`.
    """
    t_sim = case.t_end
    if case.stop_after_fall is not None:
        t_sim = min(t_sim, 0.95 * case.free_fall_time + case.stop_after_fall)
    return case.n_elements**1.5 * t_sim * math.exp(3.0 * (1.0 - case.n) ** 2)


#: Seconds of one core per unit of :func:`estimated_cost`, measured here (chaints 0.1.0,
#: whole case with its file): 2.0e-3 for NE = 20 cases stopped 20 ms after the fall (start-up
#: dominates), 7.0e-4 for T2 (NE = 100), 9.5e-4 for T2 at n = 0. The largest, for a first guess.
SECONDS_PER_COST = 2.0e-3


def seconds_per_cost(samples: list[tuple[float, float]], quantile: float = 0.5) -> float:
    """Seconds per cost unit from (estimated cost, wall seconds) of finished cases.

    The ``quantile`` of the ratios (0.5 for an estimate, 0.9 where a short
    guess is costly); :data:`SECONDS_PER_COST` when there are none.
    """
    ratios = [w / c for c, w in samples if c > 0 and math.isfinite(w) and w > 0]
    return float(np.quantile(ratios, quantile)) if ratios else SECONDS_PER_COST


@dataclass(frozen=True)
class StudyCase:
    """One case of a study: its place in the sweep and its validated parameters."""

    index: int  # flat position in the expansion (C order)
    sweep_index: tuple[int, ...]  # position along each dimension (zip: one)
    coords: dict[str, Any]  # swept key -> resolved value
    case: Case
    hash: str
    cost: float

    @property
    def filename(self) -> str:
        return f"case-{self.hash}.h5"

    def label(self) -> str:
        return " ".join(f"{k}={_fmt(v)}" for k, v in self.coords.items())


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


@dataclass
class Study:
    """A validated study: base values, sweep lists (resolved), combination, output folder."""

    name: str
    title: str
    base: dict[str, Any]  # the base case mapping (as given, file resolved)
    sweep: dict[str, list[Any]]  # key -> resolved values, in file order
    combine: str
    output: Path
    text: str = ""  # the study file's text
    source: str = "study"
    cases: list[StudyCase] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)  # ACDD attributes given
    sample: dict[str, Any] | None = None  # the validated ``sample:`` of a sampled study

    @property
    def dims(self) -> tuple[str, ...]:
        """Dataset dimensions: the swept keys (product) or ``("case",)`` (zip)."""
        return tuple(self.sweep) if self.combine == "product" else ("case",)

    @property
    def shape(self) -> tuple[int, ...]:
        if self.combine == "product":
            return tuple(len(v) for v in self.sweep.values())
        return (len(self.cases),)

    def definition(self) -> dict[str, Any]:
        """What :func:`from_definition` needs to rebuild the expansion (stored in case files).

        A sampled study stores its sampled values as a zip sweep (so a folder
        rebuilds the same cases whatever the scipy) and its ``sample`` spec
        (ranges as a list, in the order of the sample's columns).
        """
        defn = {
            "name": self.name,
            "title": self.title,
            "base": self.base,
            "sweep": [[k, v] for k, v in self.sweep.items()],  # a list: keeps the order
            "combine": self.combine,
            "metadata": self.metadata,
        }
        if self.sample is not None:
            ranges = [[k, r] for k, r in self.sample["ranges"].items()]
            defn["sample"] = {**self.sample, "ranges": ranges}
        return defn

    def definition_json(self) -> str:
        return json.dumps(self.definition(), sort_keys=True, separators=(",", ":"))

    def slice(self, k: int, m: int) -> list[StudyCase]:
        """Slice ``k`` of ``m`` (1 <= k <= m): cases dealt to balance the estimated cost.

        Greedy longest-first: cases in decreasing cost go to the slice with
        the least total so far (ties to the lowest slice). Deterministic, so
        every job-array task computes the same partition on its own.
        """
        if not (isinstance(k, int) and isinstance(m, int) and 1 <= k <= m):
            raise InputError(f"--slice: value {k}/{m} is not allowed: must be K/M with 1 <= K <= M")
        totals = [0.0] * m
        mine = []
        for sc in by_cost(self.cases):
            j = min(range(m), key=lambda i: (totals[i], i))
            totals[j] += sc.cost
            if j == k - 1:
                mine.append(sc)
        return sorted(mine, key=lambda sc: sc.index)


def by_cost(cases: list[StudyCase]) -> list[StudyCase]:
    """Most expensive first; ties in study order."""
    return sorted(cases, key=lambda sc: (-sc.cost, sc.index))


def parse_slice(text: str) -> tuple[int, int]:
    """``"K/M"`` -> (K, M) with 1 <= K <= M."""
    try:
        k, m = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise InputError(f"--slice: value {text!r} is not allowed: must be K/M, e.g. 1/4") from None
    if not 1 <= k <= m:
        raise InputError(f"--slice: value {text!r} is not allowed: must be K/M with 1 <= K <= M")
    return k, m


# ---------------------------------------------------------------- validation


def key_kind(key: str) -> str:
    """The type of a case key: "int", "str" or "float" (every other key; ``petsc`` too)."""
    ann = Case.model_fields[key].annotation
    if get_origin(ann) in (Union, UnionType):  # int | None: an int key that may be null
        ann = next(a for a in get_args(ann) if a is not NoneType)
    if ann is int:
        return "int"
    if ann is str or get_origin(ann) is Literal:
        return "str"
    return "float"


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _values(src: str, key: str, spec: Any, max_cases: int = MAX_CASES) -> list[Any]:
    """The values of one swept key, from a list or a ``{start, stop, num[, log]}`` range."""
    where = f"{src}: sweep.{key}"
    if isinstance(spec, list):
        if not spec:
            raise InputError(f"{where}: value [] is not allowed: give at least one value")
        for v in spec:
            if v is None or isinstance(v, (list, dict, bool)):
                raise InputError(
                    f"{where}: value {v!r} is not allowed: sweep values must be numbers or strings"
                )
        return list(spec)
    if isinstance(spec, Mapping):
        extra = [k for k in spec if k not in RANGE_KEYS]
        if extra:
            raise InputError(
                f"{where}: unknown range key '{extra[0]}'; allowed: start, stop, num, log"
            )
        for k in ("start", "stop", "num"):
            if k not in spec:
                raise InputError(
                    f"{where}: range {dict(spec)!r} is missing '{k}': "
                    "a range is {start, stop, num} with optional log: true"
                )
        start, stop, num, log = spec["start"], spec["stop"], spec["num"], spec.get("log", False)
        for k, v in (("start", start), ("stop", stop)):
            if not is_number(v) or not math.isfinite(v):
                raise InputError(
                    f"{where}.{k}: value {v!r} is not allowed: must be a finite number"
                )
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            raise InputError(f"{where}.num: value {num!r} is not allowed: must be an integer >= 1")
        _check_count(src, max_cases, num, f"sweep.{key}.num = {num}")
        if not isinstance(log, bool):
            raise InputError(f"{where}.log: value {log!r} is not allowed: must be true or false")
        if key_kind(key) == "str":
            raise InputError(f"{where}: a range is not allowed for a text key: give a list")
        if log:
            if start <= 0 or stop <= 0:
                raise InputError(
                    f"{where}: range {dict(spec)!r} is not allowed: log: true needs "
                    "start > 0 and stop > 0"
                )
            vals = np.geomspace(start, stop, num)
        else:
            vals = np.linspace(start, stop, num)
        if key_kind(key) == "int":
            out = [int(round(v)) for v in vals]
            if len(set(out)) != len(out):
                raise InputError(
                    f"{where}: range {dict(spec)!r} is not allowed: rounding to "
                    f"integers gives repeated values {out}"
                )
            return out
        return [float(v) for v in vals]
    raise InputError(
        f"{where}: value {spec!r} is not allowed: give a list of values or "
        "{start, stop, num} (with optional log: true)"
    )


def load_study(path: str | Path, output: str | Path | None = None) -> Study:
    """Read and validate a study file and expand it into cases (nothing runs)."""
    path = Path(path)
    data, text = read_yaml_text(path)
    return make_study(
        data, source=str(path), base_dir=path.parent, name=path.stem, text=text, output=output
    )


def make_study(
    data: Any,
    *,
    source: str = "study",
    base_dir: str | Path = ".",
    name: str = "study",
    text: str = "",
    output: str | Path | None = None,
) -> Study:
    """Validate a study mapping (see the module doc) into a :class:`Study` with its cases."""
    src = source
    base_dir = Path(base_dir)
    if not isinstance(data, Mapping):
        raise InputError(
            f"{src}: expected a mapping with keys {', '.join(STUDY_KEYS)}, "
            f"got {type(data).__name__}"
        )
    for key in data:
        if key not in STUDY_KEYS:
            raise InputError(f"{src}: unknown key '{key}'; allowed keys: {', '.join(STUDY_KEYS)}")
    title = data.get("title", name)
    if not isinstance(title, str):
        raise InputError(f"{src}: title: value {title!r} is not allowed: must be text")

    base = base_mapping(src, data.get("base"), base_dir)
    max_cases = _max_cases(src, data.get("max_cases", MAX_CASES))

    sample = None
    if "sample" in data:
        if "sweep" in data:
            raise InputError(
                f"{src}: sweep and sample are exclusive: give sweep (a grid or a zip "
                "of lists) or sample (a sampled design), not both"
            )
        if "combine" in data:
            raise InputError(
                f"{src}: combine: value {data['combine']!r} is not allowed with sample: "
                "a sample is one case per point (one 'case' dimension, like zip); "
                "remove combine"
            )
        sample = _sample_spec(src, data["sample"])
        _check_count(src, max_cases, sample["n"], f"sample.n = {sample['n']}")
        raw = sample_values(sample)
        combine = "zip"
    else:
        raw = _sweep_values(src, data.get("sweep"), max_cases)
        combine = data.get("combine", "product")
    if combine not in COMBINE:
        raise InputError(
            f"{src}: combine: value {combine!r} is not allowed: must be one of "
            + ", ".join(COMBINE)
        )
    if combine == "zip":
        lengths = {k: len(v) for k, v in raw.items()}
        if len(set(lengths.values())) > 1:
            raise InputError(
                f"{src}: combine: zip needs lists of equal length, got "
                + ", ".join(f"{k}: {n}" for k, n in lengths.items())
            )
        n = len(next(iter(raw.values())))
        _check_count(src, max_cases, n, f"zip of {n} values")
    else:
        n = math.prod(len(v) for v in raw.values())
        _check_count(
            src, max_cases, n, "product " + " x ".join(f"{len(v)} {k}" for k, v in raw.items())
        )

    metadata = _metadata(src, data.get("metadata"))

    out = output_folder(src, data.get("output", name), base_dir, output)

    study = Study(
        name=name,
        title=title,
        base=base,
        sweep={},
        combine=combine,
        output=out,
        text=text,
        source=src,
        metadata=metadata,
        sample=sample,
    )
    _expand(study, raw)
    return study


def _max_cases(src: str, value: Any) -> int:
    """The study's ``max_cases:`` (default :data:`MAX_CASES`): an integer >= 1."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise InputError(
            f"{src}: max_cases: value {value!r} is not allowed: must be an integer >= 1 "
            f"(default {MAX_CASES})"
        )
    return value


def _check_count(src: str, max_cases: int, n: int, how: str) -> None:
    """Refuse ``n`` cases (made as ``how`` says) above ``max_cases``, before any is expanded."""
    if n > max_cases:
        raise InputError(
            f"{src}: the study makes {n} cases ({how}), more than max_cases = {max_cases}: "
            f"make fewer cases, or raise the cap with max_cases: {n} in the study file"
        )


def output_folder(src: str, given: Any, base_dir: Path, override: str | Path | None) -> Path:
    """A file's ``output:`` folder (from ``base_dir``), unless the command line's ``override``."""
    if override is not None:
        return Path(override)
    if not isinstance(given, (str, Path)) or not str(given):
        raise InputError(f"{src}: output: value {given!r} is not allowed: must be a folder path")
    return base_dir / given


def base_mapping(src: str, base: Any, base_dir: Path) -> dict[str, Any]:
    """A file's ``base:`` (a case mapping, or a case file's path from ``base_dir``), validated.

    Study files and fit files share it; the mapping is returned, not the case,
    so that the file's own keys can still be applied over it.
    """
    if base is None:
        base = {}
    if isinstance(base, str):
        base_path = base_dir / base
        try:
            base = read_yaml(base_path)
        except InputError as err:
            raise InputError(f"{src}: base: {err}") from None
        if base is None:
            base = {}
        if not isinstance(base, Mapping):
            raise InputError(
                f"{src}: base file {base_path}: expected a mapping of case keys, "
                f"got {type(base).__name__}"
            )
    elif not isinstance(base, Mapping):
        raise InputError(
            f"{src}: base: value {base!r} is not allowed: must be a case mapping "
            "or the path of a case file"
        )
    base = dict(base)
    make_case(base, source=f"{src}: base")
    return base


def _sweep_values(src: str, spec: Any, max_cases: int = MAX_CASES) -> dict[str, list[Any]]:
    """The study's ``sweep:``: case key -> its values (:func:`_values`), in file order.

    A range's ``num`` above ``max_cases`` is refused before its values are made.
    """
    if not isinstance(spec, Mapping) or not spec:
        raise InputError(
            f"{src}: sweep: value {spec!r} is not allowed: must be a mapping "
            "of case keys to lists or ranges, e.g. sweep: {n: [0, 0.5, 1]} "
            "(or give sample: for a sampled design)"
        )
    for key in spec:
        if key not in Case.model_fields:
            raise InputError(
                f"{src}: sweep: unknown case key '{key}'; allowed: "
                + ", ".join(k for k in Case.model_fields if k not in NOT_SWEEPABLE)
            )
        if key in NOT_SWEEPABLE:
            raise InputError(
                f"{src}: sweep: key '{key}' cannot be swept (a mapping of solver "
                "options); sweep ts_type, rtol, atol or give PETSc options on "
                "the command line"
            )
    return {key: _values(src, key, v, max_cases) for key, v in spec.items()}


def _sample_spec(src: str, spec: Any) -> dict[str, Any]:
    """The study's ``sample:``, validated, with its defaults: method, n, seed, scramble, ranges."""
    where = f"{src}: sample"
    if not isinstance(spec, Mapping):
        raise InputError(
            f"{where}: value {spec!r} is not allowed: must be a mapping with keys "
            + ", ".join(SAMPLE_KEYS)
        )
    for key in spec:
        if key not in SAMPLE_KEYS:
            raise InputError(
                f"{where}: unknown key '{key}'; allowed keys: {', '.join(SAMPLE_KEYS)}"
            )
    for key in ("method", "n", "seed", "ranges"):
        if key not in spec:
            raise InputError(
                f"{where}: missing '{key}': a sample needs method, n, seed and ranges "
                "(the seed makes a rerun give the same cases)"
            )
    method, n, seed = spec["method"], spec["n"], spec["seed"]
    if method not in SAMPLE_METHODS:
        raise InputError(
            f"{where}.method: value {method!r} is not allowed: must be one of "
            + ", ".join(SAMPLE_METHODS)
        )
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InputError(f"{where}.n: value {n!r} is not allowed: must be an integer >= 1")
    if method == "sobol" and n & (n - 1):
        lo = 1 << (n.bit_length() - 1)
        raise InputError(
            f"{where}.n: value {n} is not allowed for sobol: must be a power of 2 "
            f"(e.g. {lo} or {2 * lo}; its balance needs it); halton, lhs and random take any n"
        )
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise InputError(f"{where}.seed: value {seed!r} is not allowed: must be an integer >= 0")
    scramble = spec.get("scramble", True)
    if not isinstance(scramble, bool):
        raise InputError(
            f"{where}.scramble: value {scramble!r} is not allowed: must be true or false"
        )
    if method == "random" and "scramble" in spec:
        raise InputError(
            f"{where}.scramble: not allowed with method random: scramble applies to "
            "lhs, sobol and halton"
        )
    ranges = spec["ranges"]
    if not isinstance(ranges, Mapping) or not ranges:
        raise InputError(
            f"{where}.ranges: value {ranges!r} is not allowed: must be a mapping of case "
            "keys to {min, max} (with optional log: true), e.g. ranges: {n: {min: 0, max: 1}}"
        )
    return {
        "method": method,
        "n": n,
        "seed": seed,
        "scramble": scramble,
        "ranges": {key: _sample_range(where, key, r) for key, r in ranges.items()},
    }


def _sample_range(where: str, key: str, spec: Any) -> dict[str, Any]:
    """One ``{min, max[, log]}`` of a sample, validated: {"min", "max", "log"}."""
    numeric = [k for k in Case.model_fields if k not in NOT_SWEEPABLE and key_kind(k) != "str"]
    if key not in Case.model_fields:
        raise InputError(
            f"{where}.ranges: unknown case key '{key}'; allowed (numeric keys): "
            + ", ".join(numeric)
        )
    if key not in numeric:
        raise InputError(
            f"{where}.ranges: key '{key}' cannot be sampled (not a number); allowed "
            "(numeric keys): " + ", ".join(numeric) + f"; sweep {key} with a list instead"
        )
    return parse_range(f"{where}.ranges.{key}", spec, integer=key_kind(key) == "int", key=key)


def parse_range(where: str, spec: Any, *, integer: bool = False, key: str = "") -> dict[str, Any]:
    """A ``{min, max[, log]}`` mapping at ``where``, validated: {"min", "max", "log"}.

    ``integer`` ranges (of the integer case key ``key``) need integer bounds.
    Sampled designs (``sample: ranges``) and fit files (``fit:``) share it.
    """
    if not isinstance(spec, Mapping):
        raise InputError(
            f"{where}: value {spec!r} is not allowed: must be {{min, max}} with optional log: true"
        )
    extra = [k for k in spec if k not in SAMPLE_RANGE_KEYS]
    if extra:
        raise InputError(f"{where}: unknown range key '{extra[0]}'; allowed: min, max, log")
    for k in ("min", "max"):
        if k not in spec:
            raise InputError(
                f"{where}: range {dict(spec)!r} is missing '{k}': "
                "a range is {min, max} with optional log: true"
            )
        v = spec[k]
        if not is_number(v) or not math.isfinite(v):
            raise InputError(f"{where}.{k}: value {v!r} is not allowed: must be a finite number")
        if integer and not isinstance(v, int):
            raise InputError(
                f"{where}.{k}: value {v!r} is not allowed: {key} is an integer key, give an integer"
            )
    lo, hi, log = spec["min"], spec["max"], spec.get("log", False)
    if not lo < hi:
        raise InputError(f"{where}: range {dict(spec)!r} is not allowed: needs min < max")
    if not isinstance(log, bool):
        raise InputError(f"{where}.log: value {log!r} is not allowed: must be true or false")
    if log and lo <= 0:
        raise InputError(f"{where}: range {dict(spec)!r} is not allowed: log: true needs min > 0")
    return {"min": lo, "max": hi, "log": log}


def unit_sample(method: str, n: int, d: int, seed: int, scramble: bool = True) -> np.ndarray:
    """``n`` points of ``method`` in the unit cube [0, 1)^d, shape (n, d).

    lhs, sobol and halton are :mod:`scipy.stats.qmc`'s engines; random is
    ``numpy.random.default_rng(seed).random``.
    """
    if method == "random":
        return np.random.default_rng(seed).random((n, d))
    from scipy.stats import qmc

    engine = {"lhs": qmc.LatinHypercube, "sobol": qmc.Sobol, "halton": qmc.Halton}[method]
    # scipy >= 1.15 takes rng= (seed= is deprecated); older versions only seed=
    arg = "rng" if "rng" in inspect.signature(engine).parameters else "seed"
    return engine(d, scramble=scramble, **{arg: seed}).random(n)


def sample_values(sample: Mapping[str, Any]) -> dict[str, list[Any]]:
    """Each sampled key's ``n`` values (a validated ``sample:``; column j is the j-th range).

    A range maps [0, 1) linearly (log: linearly in log) onto [min, max);
    float values are rounded to :data:`SAMPLE_DIGITS` significant digits. An
    integer key maps onto [min - 0.5, max + 0.5) and rounds to the nearest
    integer, so min and max are as likely as the integers between them (log:
    each integer k about as likely as log((k + 0.5) / (k - 0.5))).
    """
    ranges = sample["ranges"]
    u = unit_sample(sample["method"], sample["n"], len(ranges), sample["seed"], sample["scramble"])
    out: dict[str, list[Any]] = {}
    for j, (key, r) in enumerate(ranges.items()):
        integer = key_kind(key) == "int"
        lo, hi = (r["min"] - 0.5, r["max"] + 0.5) if integer else (r["min"], r["max"])
        if r["log"]:
            a, b = math.log(lo), math.log(hi)
            x = [math.exp(a + float(t) * (b - a)) for t in u[:, j]]
        else:
            x = [lo + float(t) * (hi - lo) for t in u[:, j]]
        if integer:
            out[key] = [min(max(round(v), r["min"]), r["max"]) for v in x]
        else:
            out[key] = [min(max(float(f"{v:.{SAMPLE_DIGITS}g}"), r["min"]), r["max"]) for v in x]
    return out


def _metadata(src: str, spec: Any) -> dict[str, str]:
    """The study's ``metadata:``: ACDD attribute names of :data:`METADATA_KEYS` to text."""
    if spec is None:
        return {}
    if not isinstance(spec, Mapping):
        raise InputError(
            f"{src}: metadata: value {spec!r} is not allowed: must be a mapping of "
            "ACDD attributes to text, e.g. metadata: {license: CC-BY-4.0}"
        )
    for key, value in spec.items():
        if key not in METADATA_KEYS:
            raise InputError(
                f"{src}: metadata: unknown key '{key}' (value {value!r}); allowed: "
                + ", ".join(METADATA_KEYS)
            )
        if not isinstance(value, str) or not value.strip():
            raise InputError(
                f"{src}: metadata.{key}: value {value!r} is not allowed: must be non-empty text"
            )
    return dict(spec)


def _expand(study: Study, raw: dict[str, list[Any]]) -> None:
    """Validate every case; resolve the sweep values (e.g. ``0`` -> ``0.0`` for a float key)."""
    keys = list(raw)
    if study.combine == "product":
        combos = [
            (idx, tuple(raw[k][i] for k, i in zip(keys, idx, strict=True)))
            for idx in itertools.product(*(range(len(raw[k])) for k in keys))
        ]
    else:
        combos = [((i,), tuple(raw[k][i] for k in keys)) for i in range(len(raw[keys[0]]))]
    resolved: dict[str, list[Any]] = {k: [None] * len(raw[k]) for k in keys}
    seen: dict[str, StudyCase] = {}
    cases = []
    what = "sweep" if study.sample is None else "sample"
    for flat, (idx, vals) in enumerate(combos):
        values = dict(zip(keys, vals, strict=True))
        label = ", ".join(f"{k}={v!r}" for k, v in values.items())
        case = make_case({**study.base, **values}, source=f"{study.source}: {what} case {label}")
        res = case.resolved()
        coords = {k: res.get(k) for k in keys}  # atol_velocity: absent when null
        if study.combine == "product":
            for k, i in zip(keys, idx, strict=True):
                resolved[k][i] = coords[k]
        h = case_hash(case)
        if h in seen:
            hint = (
                ""
                if study.sample is None
                else ": rounding an integer key made two points equal; sample fewer points, "
                "widen its range or sample a float key too"
            )
            raise InputError(
                f"{study.source}: {what}: case {label} is not allowed: it repeats "
                f"case {seen[h].label()} (same resolved parameters){hint}"
            )
        sc = StudyCase(
            index=flat,
            sweep_index=tuple(idx),
            coords=coords,
            case=case,
            hash=h,
            cost=estimated_cost(case),
        )
        seen[h] = sc
        cases.append(sc)
    if study.combine == "zip":
        resolved = {k: [sc.coords[k] for sc in cases] for k in keys}
    study.sweep = resolved
    study.cases = cases


def from_definition(
    defn: Mapping[str, Any], *, output: str | Path, text: str = "", source: str = "study"
) -> Study:
    """Rebuild a :class:`Study` from :meth:`Study.definition` (as stored in case files)."""
    sample = defn.get("sample")  # sampled studies only; the cases are the stored sweep
    if sample is not None:
        sample = {**sample, "ranges": dict(sample["ranges"])}
    study = Study(
        name=defn["name"],
        title=defn.get("title", defn["name"]),
        base=dict(defn["base"]),
        sweep={},
        combine=defn["combine"],
        output=Path(output),
        text=text,
        source=source,
        metadata=dict(defn.get("metadata", {})),  # absent from the definitions of 0.1.0
        sample=sample,
    )
    sweep = defn["sweep"]
    pairs = sweep.items() if isinstance(sweep, Mapping) else sweep
    _expand(study, {k: list(v) for k, v in pairs})
    return study
