"""The docs' tables are made from the code, and no page types one of them again.

The directives of ``docs/_ext/chaints_tables.py`` are run in a small Sphinx project (no
network, no PETSc) and their rows compared with the code they read; the API pages are
checked to cover every module of the package, and the Markdown of the README and of
``docs/`` to hold no hand-made copy of a generated table.
"""

from __future__ import annotations

import io
import re
import signal
import sys
from pathlib import Path

import pytest
from docutils import nodes
from sphinx.testing.util import SphinxTestApp

import chaints
from chaints import errors
from chaints._util.interrupt import SIGNALS
from chaints.schema.box import BOX, RUN_CONTROL
from chaints.schema.case import Case
from chaints.schema.quantities import METRICS, PARAMETERS
from chaints.store.casefile import DATASETS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import chaints_tables  # noqa: E402


def text(node: nodes.Node) -> str:
    """A node's text with Sphinx's smart quotes undone, to compare with the code's."""
    return node.astext().replace("\u2019", "'")


def build(tmp_path: Path, page: str) -> tuple[list[list[list[str]]], list[str], str]:
    """Read ``page`` (MyST) with the extension; its tables (rows of cell texts), its
    paragraphs and Sphinx's warnings."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "conf.py").write_text(
        f"import sys\nsys.path.insert(0, {str(DOCS / '_ext')!r})\n"
        "extensions = ['myst_parser', 'chaints_tables']\n"
    )
    (src / "index.md").write_text(page)
    warnings = io.StringIO()
    # SphinxTestApp: a Sphinx that undoes its global registrations, so that tests can run many
    app = SphinxTestApp("dummy", srcdir=src, freshenv=True, status=io.StringIO(), warning=warnings)
    try:
        app.build()
        tree = app.env.get_doctree("index")
    finally:
        app.cleanup()
    tables = [
        [[text(entry) for entry in row.findall(nodes.entry)] for row in t.findall(nodes.row)]
        for t in tree.findall(nodes.table)
    ]
    paragraphs = [text(p) for p in tree.findall(nodes.paragraph)]
    return tables, paragraphs, warnings.getvalue()


def test_the_box_table_is_the_box(tmp_path):
    (table,), paragraphs, warnings = build(tmp_path, "# t\n\n```{chaints-box}\n```\n")
    assert warnings == ""
    head, *rows = table
    assert head == ["key", "min", "max", "units", "why the min", "why the max"]
    assert [r[0] for r in rows] == list(BOX)
    k_c = rows[list(BOX).index("k_c")]
    assert k_c == ["k_c", "1000", "1e+08", "N/m", BOX["k_c"].why_low, BOX["k_c"].why_high]
    assert float(k_c[1]) == BOX["k_c"].low and float(k_c[2]) == BOX["k_c"].high
    assert rows[list(BOX).index("opening")][3] == "× length"  # a fraction of Case.length
    assert all(key in paragraphs[-1] for key in RUN_CONTROL)


def test_the_metrics_and_case_keys_tables_follow_the_schema(tmp_path):
    page = (
        "# t\n\n```{chaints-metrics}\n:columns: how\n\nt_fall: 'a TS *event*'\n```\n\n"
        "```{chaints-case-keys} model\n```\n\n```{chaints-case-keys} solver\n```\n"
    )
    (metrics, model, solver), _, warnings = build(tmp_path, page)
    assert warnings == ""
    assert metrics[0] == ["metric", "units", "long name", "how"]
    assert [r[:3] for r in metrics[1:]] == [[k, u or "–", n] for k, (u, n) in METRICS.items()]
    assert metrics[1][3] == "a TS event" and metrics[2][3] == ""  # Markdown, parsed
    keys = [r[0] for r in model[1:]] + [r[0] for r in solver[1:]]
    assert keys == list(Case.model_fields)  # every key once, in the schema's order
    rows = {r[0]: r for r in model[1:] + solver[1:]}
    assert rows["n_elements"][1:4] == ["1", "100", "integer, 3 … 100000"]
    assert rows["k_d"][1:4] == [PARAMETERS["k_d"][0], "1.05e+07", "number ≥ 0"]
    assert rows["axial_law"][2:4] == ["stiffening", "linear, stiffening"]
    assert rows["atol_velocity"][2] == "defaults to max(atol, VELOCITY_ATOL_FLOOR = 1e-08)"
    assert rows["petsc"][2] == "{}"


def test_a_hand_column_for_a_row_the_code_does_not_have_is_an_error(tmp_path):
    page = "# t\n\n```{chaints-metrics}\n:columns: how\n\nt_falls: typo\n```\n"
    tables, _, warnings = build(tmp_path, page)
    assert tables == []
    assert "t_falls: not a row of this table" in warnings


def test_the_case_file_table_is_the_layout(tmp_path):
    page = "# t\n\n```{chaints-case-file}\n:columns: note\n\nwave/front: NaN first\n```\n"
    (table,), _, warnings = build(tmp_path, page)
    assert warnings == ""
    rows = {r[0]: r for r in table[1:]}
    assert list(rows) == [f"/{path}" for path in DATASETS]
    units, long_name, dims = DATASETS["nodes/velocity"]
    assert rows["/nodes/velocity"] == [
        "/nodes/velocity",
        f"({', '.join(dims)})",
        units,
        long_name,
        "",
    ]
    assert rows["/wave/front"][-1] == "NaN first"


def test_the_exit_codes_table_is_the_constants_and_the_signals():
    head, rows = chaints_tables.exit_code_rows()
    assert head == ["status", "name", "meaning"]
    codes = {n: getattr(errors, n) for n in dir(errors) if n.startswith("EXIT_")}
    assert [(int(r[0]), r[1].strip("`")) for r in rows[: len(codes)]] == sorted(
        ((v, n) for n, v in codes.items())
    )
    assert all(r[2] for r in rows)  # each constant has its own comment
    assert [int(r[0]) for r in rows[len(codes) :]] == [128 + s for s in SIGNALS]
    assert rows[len(codes)][1] == f"`{signal.SIGINT.name}`" and rows[len(codes)][0] == "130"


def test_the_layers_table_is_the_import_contract_with_every_module():
    order, _ = chaints_tables.layers()
    head, rows = chaints_tables.layer_rows()
    assert [r[0] for r in rows] == [f"`chaints.{layer}`" for layer in order]
    for layer, row in zip(order, rows, strict=True):
        folder = ROOT / "chaints" / layer
        if folder.is_dir():
            found = {m for m, _ in row[2]}
            assert found == {f"chaints.{layer}.{p.stem}" for p in folder.glob("[!_]*.py")}
            assert all(line for _, line in row[2])
    assert dict((r[0], r[3]) for r in rows)["`chaints.solver`"] == "–"
    assert dict((r[0], r[3]) for r in rows)["`chaints.store`"] == "all of it"


def automodules() -> list[str]:
    text = "\n".join(p.read_text() for p in sorted((DOCS / "api").glob("*.md")))
    return re.findall(r"^\.\. automodule:: (\S+)", text, re.M)


def test_the_api_pages_document_every_module_once():
    documented = automodules()
    assert len(documented) == len(set(documented))
    package = ROOT / "chaints"
    expected = {"chaints"}
    for path in package.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] in ("_version", "__main__"):
            continue
        expected.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    assert set(documented) == expected


def test_the_facade_page_has_every_public_name():
    page = (DOCS / "api" / "chaints.md").read_text()
    named = set(re.findall(r"^\.\. auto(?:class|function):: chaints\.(\w+)", page, re.M))
    assert named == set(chaints.__all__) - {"__version__"}


def markdown_tables(text: str) -> list[tuple[int, list[str], list[str]]]:
    """(line, header cells, the first cells of its rows) of every Markdown table in ``text``."""
    out: list[tuple[int, list[str], list[str]]] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("|-"):
            start, header, cells = i + 1, lines[i].strip("|").split("|"), []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                cells.append(lines[i].split("|")[1])
                i += 1
            out.append((start, [h.strip().lower() for h in header], cells))
        else:
            i += 1
    return out


#: what a generated table lists -> (its row names, the header words of a copy of it)
GENERATED = {
    "the parameter box": (set(BOX), {"min", "max"}),
    "the metrics": (set(METRICS), {"unit", "units"}),
    "the case keys": (set(Case.model_fields), {"default", "chaints default", "allowed"}),
}


def copies(text: str) -> list[str]:
    """The tables in ``text`` that list half or more of a generated table's rows with one
    of its columns (units, defaults, bounds): a copy of it."""
    found = []
    for line, header, first_cells in markdown_tables(text):
        named = {name for cell in first_cells for name in re.findall(r"`(\w+)`", cell)}
        for what, (keys, columns) in GENERATED.items():
            if len(named & keys) >= len(keys) / 2 and columns & set(header):
                found.append(f"line {line}: a table of {what} ({len(named & keys)} of its rows)")
    return found


@pytest.mark.parametrize(
    "path", [ROOT / "README.md", *sorted(DOCS.glob("*.md"))], ids=lambda p: p.name
)
def test_no_page_types_a_generated_table_again(path):
    assert copies(path.read_text()) == [], "use the directives of docs/_ext/chaints_tables.py"


def test_the_guard_finds_a_table_typed_by_hand():
    # as the README had it before the docs were built: the metrics, typed by hand
    old = "| name | units | meaning |\n|---|---|---|\n" + "".join(
        f"| `{k}` | {u} | ... |\n" for k, (u, _) in METRICS.items()
    )
    assert copies("# README\n\n" + old) == [
        f"line 3: a table of the metrics ({len(METRICS)} of its rows)"
    ]
    # measured values of the metrics (docs/model.md, T2, T4 and T5) are not a copy
    measured = "| | T2 | T4 |\n|---|---|---|\n" + "".join(
        f"| `{k}` {u} | 0.5 | 0.4 |\n" for k, (u, _) in METRICS.items()
    )
    assert copies(measured) == []
