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
file's folder. Everything is validated before anything runs (:class:`StudyFile`,
a pydantic model; :func:`load_study` reads, validates and expands a file): every
error is one :class:`~chaints.errors.InputError` line naming the key, the value
and what is allowed (:mod:`chaints.schema.inputs`). Each expanded case is a
validated :class:`~chaints.schema.case.Case`.

A case is named by a hash of its resolved parameters (:func:`case_hash`),
so its file ``case-<16 hex>.h5`` does not depend on the study it came from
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
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Discriminator,
    Field,
    PlainValidator,
    PrivateAttr,
    Tag,
    ValidationInfo,
    model_validator,
)

from .._util.yamlfile import read_yaml
from ..errors import InputError
from .case import Case
from .inputs import InputModel, nested, refuse, unknown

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
#: case keys that cannot be swept nor sampled (a mapping of solver options)
NOT_SWEEPABLE = ("petsc",)
#: significant digits of a sampled float value (the case hashes then do not hang on the
#: last bits of exp and log on one machine or another)
SAMPLE_DIGITS = 12


def case_json(case: Case) -> str:
    """Canonical JSON of ``case.resolved()``: sorted keys, no spaces, exact floats."""
    return json.dumps(case.resolved(), sort_keys=True, separators=(",", ":"))


#: hex digits of a case hash: a collision among 10^6 cases has odds of about 3e-8
HASH_DIGITS = 16


def case_hash(case: Case) -> str:
    """First 16 hex digits (64 bits) of the sha256 of :func:`case_json` (12 up to chaints 0.2.0)."""
    return hashlib.sha256(case_json(case).encode()).hexdigest()[:HASH_DIGITS]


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
    """One case of a study: its place in the sweep and its validated parameters.

    Attributes
    ----------
    index
        Flat position in the expansion (C order for a product).
    sweep_index
        Position along each dimension of the dataset (zip, sample: one).
    coords
        Swept key -> its resolved value in this case.
    case
        The validated case (the base with the swept values).
    hash
        :func:`case_hash` of ``case``: names its file.
    cost
        :func:`estimated_cost` of ``case``.
    """

    index: int  # flat position in the expansion (C order)
    sweep_index: tuple[int, ...]  # position along each dimension (zip: one)
    coords: dict[str, Any]  # swept key -> resolved value
    case: Case
    hash: str
    cost: float

    @property
    def filename(self) -> str:
        """The case file's name, ``case-<hash>.h5``."""
        return f"case-{self.hash}.h5"

    def label(self) -> str:
        """``key=value`` of each swept key, for messages and progress lines."""
        return " ".join(f"{k}={_fmt(v)}" for k, v in self.coords.items())


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


@dataclass
class Study:
    """A validated study: base values, sweep lists (resolved), combination, output folder.

    Made by :func:`load_study` (:meth:`StudyFile.expand`) from a study file, or by
    :func:`from_definition` from what a folder stores.

    Attributes
    ----------
    name
        The study's name (the file's stem): the dataset's and the folder's default name.
    title
        Free text (default: the name).
    base
        The base case mapping, as given (a base file read).
    sweep
        Swept key -> its resolved values, in file order (zip, sample: one per case).
    combine
        "product" or "zip" (a sample: "zip").
    output
        The output folder.
    text
        The study file's text.
    source
        What error lines start with (the file's path).
    cases
        Every case, in expansion order.
    metadata
        ACDD attributes the file gives the dataset.
    sample
        The validated ``sample:`` of a sampled study (method, n, seed, scramble, ranges).
    """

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
        if not 1 <= k <= m:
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


# ---------------------------------------------------------------- the study file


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
    """An int or a float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


#: the case keys a sweep may vary, and those a sample may (the numeric ones)
SWEEPABLE = tuple(k for k in Case.model_fields if k not in NOT_SWEEPABLE)
SAMPLEABLE = tuple(k for k in SWEEPABLE if key_kind(k) != "str")
SWEEP_RULE = (
    "must be a mapping of case keys to lists or ranges, e.g. sweep: {n: [0, 0.5, 1]} "
    "(or give sample: for a sampled design)"
)
SWEEP_VALUES_RULE = "give a list of values or {start, stop, num} (with optional log: true)"


def _finite(value: Any) -> Any:
    """A finite number, as given: an integer bound stays an integer in the study's definition."""
    if is_number(value) and math.isfinite(value):
        return value
    raise refuse("must be a finite number")


#: a finite int or float, kept as given
Number = Annotated[float, PlainValidator(_finite)]


def _case_mapping(value: Any, info: ValidationInfo) -> dict[str, Any]:
    """A file's ``base:`` as given (a case file's path read from base_dir), checked as a case."""
    if value is None:
        return {}
    if isinstance(value, str):
        path = Path((info.context or {}).get("base_dir", ".")) / value
        value = read_yaml(path)  # an InputError is a ValueError: its line is passed on
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise ValueError(f"{path}: expected a mapping of case keys, got {type(value).__name__}")
    elif not isinstance(value, Mapping):
        raise refuse("must be a case mapping or the path of a case file")
    nested(Case, value)
    return dict(value)


def _folder(value: Any) -> str | Path:
    if isinstance(value, (str, Path)) and str(value):
        return value
    raise refuse("must be a folder path")


#: a case mapping, kept as given so that the file's own keys still apply over it
CaseMapping = Annotated[dict[str, Any], PlainValidator(_case_mapping)]
#: an output folder's path (from ``base_dir``)
Folder = Annotated[str, PlainValidator(_folder)]


class InputFile(InputModel):
    """What study and fit files share: ``title``, ``base``, ``output``, and where they were read.

    The validation context (:meth:`~chaints.schema.inputs.InputModel.read` fills
    it from the path) gives ``source`` (what messages start with), ``name`` (the
    default title and output folder), ``text`` (the file's text, kept with the
    results), ``base_dir`` (relative paths are taken from it; default ``.``) and
    ``output`` (a folder that overrides the file's, e.g. from the command line).
    """

    title: str = ""  # default: the name
    base: CaseMapping = Field(default_factory=dict)
    output: Folder = ""  # default: the name

    _source: str = PrivateAttr("")
    _name: str = PrivateAttr("")
    _text: str = PrivateAttr("")
    _title: str = PrivateAttr("")
    _output: Path = PrivateAttr(Path())

    @model_validator(mode="after")
    def _whence(self, info: ValidationInfo) -> InputFile:
        ctx = info.context or {}
        given = self.model_fields_set
        self._source = ctx.get("source", self.kind)
        self._name = ctx.get("name", self.kind)
        self._text = ctx.get("text", "")
        self._title = self.title if "title" in given else self._name
        if ctx.get("output") is not None:
            self._output = Path(ctx["output"])
        else:
            folder = self.output if "output" in given else self._name
            self._output = Path(ctx.get("base_dir", ".")) / folder
        return self


class SweepRange(InputModel):
    """A swept key's ``{start, stop, num[, log]}``: ``num`` values from start to stop.

    Evenly spaced (``numpy.linspace``), or evenly in log with ``log: true``
    (``numpy.geomspace``, start and stop > 0); an integer key's values are rounded.
    """

    needs: ClassVar[str] = "a range is {start, stop, num} with optional log: true"

    start: Number
    stop: Number
    num: int = Field(ge=1)
    log: bool = False

    @model_validator(mode="after")
    def _positive(self) -> SweepRange:
        if self.log and (self.start <= 0 or self.stop <= 0):
            raise refuse("log: true needs start > 0 and stop > 0")
        return self

    def given(self) -> dict[str, Any]:
        """The range as given."""
        return {k: getattr(self, k) for k in type(self).model_fields if k in self.model_fields_set}


def _range_values(key: str, r: SweepRange) -> list[Any]:
    """The values of ``r`` for the case key ``key`` (rounded for an integer key)."""
    vals = np.geomspace(r.start, r.stop, r.num) if r.log else np.linspace(r.start, r.stop, r.num)
    if key_kind(key) == "int":
        out = [int(round(v)) for v in vals]
        if len(set(out)) != len(out):
            raise refuse(
                f"rounding to integers gives repeated values {out}",
                key=f"sweep.{key}",
                value=r.given(),
            )
        return out
    return [float(v) for v in vals]


def _value_list(values: list[Any]) -> list[Any]:
    if not values:
        raise refuse("give at least one value")
    for v in values:
        if v is None or isinstance(v, (list, dict, bool)):
            raise refuse("sweep values must be numbers or strings", value=v)
    return values


def _values_kind(value: Any) -> str | None:
    """Which a swept key's values are: a "list", a "range" (a mapping), or neither (None)."""
    if isinstance(value, list):
        return "list"
    return "range" if isinstance(value, Mapping) else None


#: a swept key's values: a list, or a range
SweepValues = Annotated[
    Annotated[list[Any], AfterValidator(_value_list), Tag("list")]
    | Annotated[SweepRange, Tag("range")],
    Discriminator(
        _values_kind,
        custom_error_type="refused",
        custom_error_message=SWEEP_VALUES_RULE,
        custom_error_context={"rule": SWEEP_VALUES_RULE},
    ),
]


def _sweep_keys(value: Any) -> Any:
    """The sweep is a mapping of sweepable case keys."""
    if not isinstance(value, Mapping) or not value:
        raise refuse(SWEEP_RULE)
    for key, spec in value.items():
        if key not in Case.model_fields:
            raise unknown(key, spec, SWEEPABLE)
        if key in NOT_SWEEPABLE:
            raise refuse(
                "cannot be swept (a mapping of solver options); sweep ts_type, rtol, atol or "
                "give PETSc options on the command line",
                key=key,
                value=spec,
            )
    return dict(value)


def _no_text_ranges(sweep: dict[str, Any]) -> dict[str, Any]:
    for key, spec in sweep.items():
        if isinstance(spec, SweepRange) and key_kind(key) == "str":
            raise refuse(
                "a range is not allowed for a text key: give a list", key=key, value=spec.given()
            )
    return sweep


#: a study's ``sweep:``: case key -> a list or a range, in file order
Sweep = Annotated[
    dict[str, SweepValues], BeforeValidator(_sweep_keys), AfterValidator(_no_text_ranges)
]


class Range(InputModel):
    """A ``{min, max[, log]}`` range: a sample's (``sample: ranges``) or a fit's (``fit:``).

    ``log: true`` means linear in log (min > 0). The bounds are kept as given.
    """

    needs: ClassVar[str] = "a range is {min, max} with optional log: true"

    min: Number
    max: Number
    log: bool = False

    @model_validator(mode="after")
    def _order(self) -> Range:
        if not self.min < self.max:
            raise refuse("needs min < max")
        if self.log and self.min <= 0:
            raise refuse("log: true needs min > 0")
        return self


def _sample_keys(value: Any) -> Any:
    """A sample's ranges map numeric case keys."""
    if not isinstance(value, Mapping) or not value:
        raise refuse(
            "must be a mapping of case keys to {min, max} (with optional log: true), "
            "e.g. ranges: {n: {min: 0, max: 1}}"
        )
    for key, r in value.items():
        if key not in Case.model_fields:
            raise unknown(key, r, SAMPLEABLE)
        if key not in SAMPLEABLE:
            why = (
                "(a mapping of solver options)"
                if key in NOT_SWEEPABLE
                else f"(not a number): sweep {key} with a list instead"
            )
            raise refuse(
                f"cannot be sampled {why}; numeric keys: " + ", ".join(SAMPLEABLE),
                key=key,
                value=r,
            )
    return dict(value)


class Sample(InputModel):
    """A sampled design (``sample:``): ``n`` points of ``method`` in the box of ``ranges``.

    The ``seed`` makes a rerun draw the same points (:func:`sample_values`);
    ``scramble`` (default true) applies to lhs, sobol and halton. An integer
    key's range needs integer bounds; sobol needs n a power of 2.
    """

    needs: ClassVar[str] = (
        "a sample needs method, n, seed and ranges (the seed makes a rerun give the same cases)"
    )

    method: Literal["lhs", "sobol", "halton", "random"]
    n: int = Field(ge=1)
    seed: int = Field(ge=0)
    scramble: bool = True
    ranges: Annotated[dict[str, Range], BeforeValidator(_sample_keys)]

    @model_validator(mode="after")
    def _rules(self) -> Sample:
        n = self.n
        if self.method == "sobol" and n & (n - 1):
            lo = 1 << (n.bit_length() - 1)
            raise refuse(
                f"sobol needs a power of 2 (e.g. {lo} or {2 * lo}; its balance needs it); "
                "halton, lhs and random take any n",
                key="n",
                value=n,
            )
        if self.method == "random" and "scramble" in self.model_fields_set:
            raise refuse(
                "method random does not scramble (scramble applies to lhs, sobol and halton)",
                key="scramble",
                value=self.scramble,
            )
        for key, r in self.ranges.items():
            for bound in ("min", "max"):
                v = getattr(r, bound)
                if key_kind(key) == "int" and not isinstance(v, int):
                    raise refuse(
                        f"{key} is an integer key, give an integer",
                        key=f"ranges.{key}.{bound}",
                        value=v,
                    )
        return self

    def spec(self) -> dict[str, Any]:
        """The sample as :attr:`Study.sample` keeps it: method, n, seed, scramble, ranges."""
        ranges = {k: {"min": r.min, "max": r.max, "log": r.log} for k, r in self.ranges.items()}
        return {
            "method": self.method,
            "n": self.n,
            "seed": self.seed,
            "scramble": self.scramble,
            "ranges": ranges,
        }


def _metadata(value: Any) -> dict[str, str]:
    """A study's ``metadata:``: ACDD attribute names of :data:`METADATA_KEYS` to text."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise refuse(
            "must be a mapping of ACDD attributes to text, e.g. metadata: {license: CC-BY-4.0}"
        )
    for key, text in value.items():
        if key not in METADATA_KEYS:
            raise unknown(key, text, METADATA_KEYS)
        if not isinstance(text, str) or not text.strip():
            raise refuse("must be non-empty text", key=key, value=text)
    return dict(value)


class StudyFile(InputFile):
    """A study file (see the module doc), validated; :meth:`expand` makes its :class:`Study`.

    Everything but the cases themselves is checked here, in this order: each
    key's type and rule, then sweep xor sample, the number of cases against
    ``max_cases`` (before any value is made or point drawn: a range's ``num``,
    the zip's length or the product's size, the sample's ``n``), the lists a
    zip combines (equal lengths), an integer range's rounding (no repeats).

    Raises
    ------
    InputError
        From :meth:`~chaints.schema.inputs.InputModel.read` and
        :meth:`~chaints.schema.inputs.InputModel.parse`: the first error in one line,
        e.g. ``s.yaml: key 'sweep.n.num': value 0 is not allowed: must be >= 1``.
    """

    kind: ClassVar[str] = "study"
    needs: ClassVar[str] = "give sweep: (case keys to lists or ranges) or sample: (a design)"

    sweep: Sweep = Field(default_factory=dict)
    sample: Sample | None = None
    combine: Literal["product", "zip"] = "product"
    metadata: Annotated[dict[str, str], PlainValidator(_metadata)] = Field(default_factory=dict)
    max_cases: int = Field(MAX_CASES, ge=1)

    _values: dict[str, list[Any]] = PrivateAttr(default_factory=dict)

    @model_validator(mode="after")
    def _cases(self) -> StudyFile:
        given = self.model_fields_set
        if "sample" in given:
            if "sweep" in given:
                raise ValueError(
                    "sweep and sample are exclusive: give sweep (a grid or a zip of lists) "
                    "or sample (a sampled design), not both"
                )
            if "combine" in given:
                raise refuse(
                    "a sample is one case per point (one 'case' dimension, like zip): "
                    "remove combine",
                    key="combine",
                    value=self.combine,
                )
            if self.sample is None:
                rule = "must be a mapping with keys " + ", ".join(Sample.model_fields)
                raise refuse(rule, key="sample", value=None)
            self._count(self.sample.n, f"sample.n = {self.sample.n}")
            self._values = sample_values(self.sample.spec())
            return self
        if "sweep" not in given:
            raise refuse(SWEEP_RULE, key="sweep", value=None)
        for key, spec in self.sweep.items():
            if isinstance(spec, SweepRange):
                self._count(spec.num, f"sweep.{key}.num = {spec.num}")
        values = {
            key: _range_values(key, spec) if isinstance(spec, SweepRange) else list(spec)
            for key, spec in self.sweep.items()
        }
        if self.combine == "zip":
            lengths = {k: len(v) for k, v in values.items()}
            if len(set(lengths.values())) > 1:
                raise refuse(
                    "zip needs lists of equal length, and these are "
                    + ", ".join(f"{k}: {n}" for k, n in lengths.items()),
                    key="combine",
                    value=self.combine,
                )
            n = len(next(iter(values.values())))
            self._count(n, f"zip of {n} values")
        else:
            n = math.prod(len(v) for v in values.values())
            self._count(n, "product " + " x ".join(f"{len(v)} {k}" for k, v in values.items()))
        self._values = values
        return self

    def _count(self, n: int, how: str) -> None:
        """Refuse ``n`` cases (made as ``how`` says) above ``max_cases``."""
        if n > self.max_cases:
            raise ValueError(
                f"the study makes {n} cases ({how}), more than max_cases = {self.max_cases}: "
                f"make fewer cases, or raise the cap with max_cases: {n} in the study file"
            )

    def expand(self) -> Study:
        """The study with its cases, each a validated :class:`~chaints.schema.case.Case`.

        Returns
        -------
        Study
            Named, titled and placed as the validation context says.

        Raises
        ------
        InputError
            A case of the sweep or sample that is not a valid case (the base with its
            values, named), or that repeats another one.
        """
        sample = None if self.sample is None else self.sample.spec()
        study = Study(
            name=self._name,
            title=self._title,
            base=dict(self.base),
            sweep={},
            combine="zip" if sample is not None else self.combine,
            output=self._output,
            text=self._text,
            source=self._source,
            metadata=dict(self.metadata),
            sample=sample,
        )
        _expand(study, self._values)
        return study


def load_study(path: str | Path, output: str | Path | None = None) -> Study:
    """Read and validate a study file and expand it into cases (nothing runs).

    Parameters
    ----------
    path
        The study file (YAML, see the module doc); its relative paths are taken
        from its folder, and its name is the study's.
    output
        The output folder, instead of the file's ``output:``.

    Returns
    -------
    Study
        The study and its cases.

    Raises
    ------
    InputError
        Anything wrong with the file or a case of it, in one line starting with the path.
    """
    return StudyFile.read(path, output=output).expand()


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
        case = Case.parse({**study.base, **values}, source=f"{study.source}: {what} case {label}")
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
    """Rebuild a :class:`Study` from :meth:`Study.definition` (as stored in case files).

    Parameters
    ----------
    defn
        The definition (``study.json``, a case file's attribute); those of 0.1.0
        have no metadata.
    output
        The study's folder.
    text, source
        The study file's text, and what error lines start with.

    Returns
    -------
    Study
        The study with the same cases (hashes, order) as the one that wrote it.

    Raises
    ------
    InputError
        A stored case that is no longer a valid case.
    """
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
