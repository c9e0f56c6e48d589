"""Sphinx directives that make the docs' tables from the code, so that no table is typed twice.

=====================  =====================================================================
directive              rows, from
=====================  =====================================================================
``chaints-box``        the parameter box, :data:`chaints.schema.box.BOX`, then a paragraph
                       naming the run-control and per-element keys (``RUN_CONTROL``,
                       ``PER_ELEMENT``)
``chaints-case-keys``  the case keys (``model`` or ``solver``), ``Case.model_fields``: default,
                       what is allowed; units and long name from ``quantities.PARAMETERS``
``chaints-metrics``    :data:`chaints.schema.quantities.METRICS`: name, units, long name
``chaints-case-file``  the arrays of a case file, ``chaints.store.casefile.DATASETS``: path,
                       dimensions, units, long name
``chaints-exit-codes`` the ``EXIT_*`` constants of :mod:`chaints.errors` and their ``#:``
                       comments, then 128 + signum for the signals a run stops on
``chaints-layers``     the layers contract of ``pyproject.toml`` (``[tool.importlinter]``), top
                       to bottom: each package's first docstring line and its modules
=====================  =====================================================================

A table may take more columns, written by hand: name them in ``:columns:`` and give them in
the directive's body as YAML, row key -> text (one column) or list of texts (Markdown inline,
as the page). A key that is not a row of the table is an error: when the code renames a
metric or a key, the build says so. Each table's rows come from a function of this module
(``box_rows`` ...) that returns plain text, so that a test can check them against the code.
"""

from __future__ import annotations

import ast
import re
import signal
import sys
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from docutils import nodes
from docutils.parsers.rst import directives
from sphinx import addnodes
from sphinx.errors import ExtensionError
from sphinx.util.docutils import SphinxDirective

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "chaints"
#: the keys that join the model's in the parameter table: how its values are read
MODEL_EXTRA = ("reference_elements",)
#: the bounds a pydantic field's metadata may carry (annotated_types), as written in the table
BOUNDS = {"ge": "≥", "gt": ">", "le": "≤", "lt": "<", "min_length": "length ≥"}

Row = list[Any]  # cells: str (text as it is), Markdown, or a list of (module, first line)


class Markdown(str):
    """A cell in MyST inline markup (code, roles, emphasis); a plain ``str`` is shown as it is."""


def code(text: Any) -> Markdown:
    return Markdown(f"`{text}`")


def rst_inline(text: str) -> Markdown:
    """A docstring's reStructuredText inline markup as MyST: ``:role:`x``` and double
    backquotes (the pages are MyST; the docstrings, reStructuredText)."""
    text = re.sub(r":(\w+(?::\w+)?):`([^`]+)`", r"{\1}`\2`", text)
    return Markdown(re.sub(r"``(.+?)``", r"`\1`", text))


def number(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def units(text: str) -> str:
    """CF/UDUNITS units as written in the files; none (``""``) as a dash."""
    return text or "–"


# --- the rows ---------------------------------------------------------------------------


def box_rows() -> tuple[Row, list[Row]]:
    """The parameter box: key, min, max, units (or the attribute the bounds are a fraction
    of), why the min, why the max."""
    from chaints.schema.box import BOX

    head = ["key", "min", "max", "units", "why the min", "why the max"]
    rows = [
        [
            code(key),
            number(b.low),
            number(b.high),
            Markdown(f"× {code(b.scale)}") if b.scale else units(b.units),
            b.why_low,
            b.why_high,
        ]
        for key, b in BOX.items()
    ]
    return head, rows


def box_note() -> Markdown:
    """What the box table leaves out: the run-control keys, the keys checked per element."""
    from chaints.schema.box import PER_ELEMENT, RUN_CONTROL

    return Markdown(
        "The run-control keys ("
        + ", ".join(code(k) for k in RUN_CONTROL)
        + ") take any value the schema takes. With `reference_elements` set, "
        + ", ".join(code(k) for k in PER_ELEMENT)
        + " are checked at their per-element values, the ones the kernels use."
    )


def _allowed(field: Any) -> str | Markdown:
    """What the schema allows for one field: its type and its bounds."""
    ann = field.annotation
    args = [a for a in typing.get_args(ann) if a is not type(None)]
    if isinstance(ann, types.UnionType) and len(args) == 1:
        ann = args[0]
    if typing.get_origin(ann) is typing.Literal:
        return Markdown(", ".join(code(a) for a in typing.get_args(ann)))
    if typing.get_origin(ann) is dict:
        return "a mapping of PETSc options"
    bounds = {a: getattr(m, a) for m in field.metadata for a in BOUNDS if hasattr(m, a)}
    if ann is str:
        return "text" + (", not empty" if bounds.get("min_length") else "")
    kind = "integer" if ann is int else "number"
    if "ge" in bounds and "le" in bounds:
        return f"{kind}, {number(bounds['ge'])} … {number(bounds['le'])}"
    limits = [f"{BOUNDS[a]} {number(bounds[a])}" for a in ("gt", "ge", "lt", "le") if a in bounds]
    return f"{kind} {', '.join(limits)}".strip()


def _default(field: Any) -> str | Markdown:
    """The field's default; for an unset one (``None``) what its description says it
    means, with the value of any constant of :mod:`chaints.schema.case` it names."""
    from chaints.schema import case

    if field.default_factory is not None:
        return code(field.default_factory())
    if field.default is None:
        text = field.description or "unset"
        for word in text.replace("(", " ").replace(")", " ").replace(",", " ").split():
            if word.isupper() and isinstance(getattr(case, word, None), (int, float)):
                text = text.replace(word, f"{word} = {number(getattr(case, word))}")
        return text
    return code(field.default) if isinstance(field.default, str) else number(field.default)


def case_key_rows(which: str) -> tuple[Row, list[Row]]:
    """The case keys of ``which`` (``model``: the model's keys and ``reference_elements``;
    ``solver``: the others): key, units, default, allowed, long name."""
    from chaints.schema.case import Case
    from chaints.schema.quantities import MODEL_KEYS, PARAMETERS

    model = set(MODEL_KEYS) | set(MODEL_EXTRA)
    if which not in ("model", "solver"):
        raise ExtensionError(f"chaints-case-keys: {which!r}: must be 'model' or 'solver'")
    head = ["key", "units", "default", "allowed", "long name"]
    rows = []
    for key, field in Case.model_fields.items():
        if (key in model) != (which == "model"):
            continue
        unit, long_name = PARAMETERS.get(key, ("", ""))
        rows.append([code(key), units(unit), _default(field), _allowed(field), long_name])
    return head, rows


def metric_rows() -> tuple[Row, list[Row]]:
    """Every metric: name, units, long name (as in the case files and the dataset)."""
    from chaints.schema.quantities import METRICS

    head = ["metric", "units", "long name"]
    return head, [[code(k), units(u), name] for k, (u, name) in METRICS.items()]


def case_file_rows() -> tuple[Row, list[Row]]:
    """The arrays of a case file: path, dimensions, units, long name."""
    from chaints.store.casefile import DATASETS

    head = ["array", "dimensions", "units", "long name"]
    rows = [
        [code(f"/{path}"), f"({', '.join(dims)})", units(u), name]
        for path, (u, name, dims) in DATASETS.items()
    ]
    return head, rows


def exit_code_rows() -> tuple[Row, list[Row]]:
    """The exit status of a ``chaints`` command: the ``EXIT_*`` constants with their ``#:``
    comments, then 128 + signum for each signal a run stops on."""
    from sphinx.pycode import ModuleAnalyzer

    from chaints import errors
    from chaints._util.interrupt import SIGNALS

    docs = ModuleAnalyzer.for_module("chaints.errors").find_attr_docs()
    rows = []
    for (_, name), lines in docs.items():
        if name.startswith("EXIT_"):
            meaning = rst_inline(" ".join(lines).strip())
            rows.append([str(getattr(errors, name)), code(name), meaning])
    rows.sort(key=lambda r: int(r[0]))
    for signum in SIGNALS:
        rows.append(
            [
                str(128 + signum),
                code(signal.Signals(signum).name),
                f"stopped by {signal.Signals(signum).name} (128 + {signum}): what was done "
                "is kept and one line says what; rerun the same command to go on",
            ]
        )
    return ["status", "name", "meaning"], rows


def _first_line(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text()))
    if not doc:
        raise ExtensionError(f"chaints-layers: {path} has no docstring")
    return doc.strip().splitlines()[0]


def layers() -> tuple[list[str], list[str]]:
    """The layers contract (top first) and the modules that need no PETSc, from
    ``pyproject.toml``."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    contracts = config["contracts"]
    order = next(c for c in contracts if c["type"] == "layers")["layers"]
    free = next(c for c in contracts if c["type"] == "forbidden")["source_modules"]
    return order, free


def layer_rows() -> tuple[Row, list[list[Any]]]:
    """One row per layer, top first: the package (or module), its docstring's first line,
    its modules with theirs, and which of them import neither PETSc nor MPI.

    The modules cell is a list of (module, first line) pairs; the others are text.
    """
    order, free = layers()
    rows: list[list[Any]] = []
    for layer in order:
        name = f"chaints.{layer}"
        folder = PACKAGE / layer
        if folder.is_dir():
            line = rst_inline(_first_line(folder / "__init__.py"))
            modules = [
                (f"{name}.{p.stem}", rst_inline(_first_line(p)))
                for p in sorted(folder.glob("*.py"))
                if p.stem != "__init__"
            ]
        else:
            line = rst_inline(_first_line(PACKAGE / f"{layer}.py"))
            modules = []
        if name in free:
            without = "all of it"
        else:
            some = [m.rsplit(".", 1)[1] for m in free if m.startswith(name + ".")]
            without = Markdown(", ".join(code(m) for m in some)) if some else "–"
        rows.append([code(name), line, modules, without])
    head = ["layer", "its one job", "modules", "needs no PETSc or MPI"]
    return head, rows


# --- the directives ---------------------------------------------------------------------


class Table(SphinxDirective):
    """A table from one of the row functions above, plus hand-written ``:columns:``."""

    optional_arguments = 1
    has_content = True
    option_spec = {"columns": directives.unchanged}

    def rows(self) -> tuple[Row, list[list[Any]]]:
        raise NotImplementedError

    #: the files the rows are read from (below the repository): a change rebuilds the page
    sources: tuple[str, ...] = ()

    def run(self) -> list[nodes.Node]:
        for source in self.sources:
            for path in sorted(ROOT.glob(source)):
                self.env.note_dependency(str(path))
        head, rows = self.rows()
        extra = [c.strip() for c in self.options.get("columns", "").split(",") if c.strip()]
        if extra:
            given = yaml.safe_load("\n".join(self.content)) if self.content else {}
            given = {} if given is None else given
            if not isinstance(given, dict):
                raise self.error(f"{self.name}: the body must be a mapping: row key -> text")
            keys = [self._key(r[0]) for r in rows]
            unknown = sorted(set(map(str, given)) - set(keys))
            if unknown:
                raise self.error(
                    f"{self.name}: {', '.join(unknown)}: not a row of this table "
                    f"(rows: {', '.join(keys)})"
                )
            head = head + extra
            for row, key in zip(rows, keys, strict=True):
                cells = given.get(key, [])
                cells = [cells] if isinstance(cells, str) else list(cells)
                if len(cells) > len(extra):
                    raise self.error(f"{self.name}: {key}: more cells than :columns:")
                row.extend(Markdown(c) for c in cells + [""] * (len(extra) - len(cells)))
        elif self.content:
            raise self.error(f"{self.name}: a body needs :columns:")
        return [self.table(head, rows), *self.after()]

    def after(self) -> list[nodes.Node]:
        return []

    @staticmethod
    def _key(cell: str) -> str:
        return cell.strip("`").lstrip("/")

    def inline(self, text: str) -> list[nodes.Node]:
        found, messages = self.state.inline_text(text, self.lineno)
        return [*found, *messages]

    def cell(self, value: Any) -> nodes.entry:
        entry = nodes.entry()
        if isinstance(value, list):  # (module, first line) pairs
            items = nodes.bullet_list()
            for module, line in value:
                ref = addnodes.pending_xref(
                    "",
                    nodes.literal(module, module.rsplit(".", 1)[1]),
                    refdomain="py",
                    reftype="mod",
                    reftarget=module,
                    refexplicit=True,
                    refwarn=True,
                )
                para = nodes.paragraph("", "", ref, nodes.Text(": "), *self.inline(line))
                items += nodes.list_item("", para)
            entry += items
        elif isinstance(value, Markdown):
            entry += nodes.paragraph("", "", *self.inline(value))
        else:
            entry += nodes.paragraph("", value)
        return entry

    def table(self, head: Sequence[str], rows: Sequence[Sequence[Any]]) -> nodes.table:
        group = nodes.tgroup(cols=len(head))
        # relative widths for the text and LaTeX writers (HTML sizes columns itself)
        for i, h in enumerate(head):
            longest = max([len(h)] + [len(str(r[i])) for r in rows])
            group += nodes.colspec(colwidth=min(longest, 40))
        thead = nodes.thead()
        thead += nodes.row("", *(nodes.entry("", nodes.paragraph("", h)) for h in head))
        tbody = nodes.tbody()
        for r in rows:
            tbody += nodes.row("", *(self.cell(c) for c in r))
        group += thead
        group += tbody
        table = nodes.table("", group, classes=["chaints-generated"])
        self.set_source_info(table)
        return table


class BoxTable(Table):
    sources = ("chaints/schema/box.py", "chaints/schema/case.py")

    def rows(self) -> tuple[Row, list[list[Any]]]:
        return box_rows()

    def after(self) -> list[nodes.Node]:
        return [nodes.paragraph("", "", *self.inline(box_note()))]


class CaseKeysTable(Table):
    sources = ("chaints/schema/case.py", "chaints/schema/quantities.py")

    required_arguments = 1
    optional_arguments = 0

    def rows(self) -> tuple[Row, list[list[Any]]]:
        return case_key_rows(self.arguments[0])


class MetricsTable(Table):
    sources = ("chaints/schema/quantities.py",)

    def rows(self) -> tuple[Row, list[list[Any]]]:
        return metric_rows()


class CaseFileTable(Table):
    sources = ("chaints/store/casefile.py",)

    def rows(self) -> tuple[Row, list[list[Any]]]:
        return case_file_rows()


class ExitCodesTable(Table):
    sources = ("chaints/errors.py", "chaints/_util/interrupt.py")

    def rows(self) -> tuple[Row, list[list[Any]]]:
        return exit_code_rows()


class LayersTable(Table):
    sources = ("pyproject.toml", "chaints/*.py", "chaints/*/*.py")

    def rows(self) -> tuple[Row, list[list[Any]]]:
        return layer_rows()


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("chaints-box", BoxTable)
    app.add_directive("chaints-case-keys", CaseKeysTable)
    app.add_directive("chaints-metrics", MetricsTable)
    app.add_directive("chaints-case-file", CaseFileTable)
    app.add_directive("chaints-exit-codes", ExitCodesTable)
    app.add_directive("chaints-layers", LayersTable)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
