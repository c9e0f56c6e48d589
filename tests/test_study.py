"""The study schema: expansion, ranges, hashes, slices, and bad study files (exit 2, one line)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from chaints.cli import main
from chaints.errors import InputError
from chaints.schema.case import Case
from chaints.schema.study import (
    StudyFile,
    case_hash,
    case_json,
    estimated_cost,
    from_definition,
    load_study,
    parse_slice,
)

from _sweeputil import chaints, write_study


def test_product_expansion_order_and_coords(tmp_path):
    s = StudyFile.parse(
        {"base": {"n_elements": 20}, "sweep": {"n": [0, 0.5, 1], "opening": [0.045, 0.087]}},
        base_dir=tmp_path,
        name="s",
    ).expand()
    assert s.dims == ("n", "opening") and s.shape == (3, 2)
    assert len(s.cases) == 6
    # resolved values: n is a float key, so 0 -> 0.0
    assert s.sweep == {"n": [0.0, 0.5, 1.0], "opening": [0.045, 0.087]}
    assert all(isinstance(v, float) for v in s.sweep["n"])
    assert [c.sweep_index for c in s.cases] == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)]
    c = s.cases[3]
    assert c.coords == {"n": 0.5, "opening": 0.087}
    assert c.case.n == 0.5 and c.case.opening == 0.087 and c.case.n_elements == 20
    assert s.output == tmp_path / "s"


def test_zip_and_ranges(tmp_path):
    s = StudyFile.parse(
        {
            "sweep": {
                "opening": {"start": 0.02, "stop": 0.2, "num": 3},
                "k_d": {"start": 1e4, "stop": 1e6, "num": 3, "log": True},
            },
            "combine": "zip",
        },
        base_dir=tmp_path,
    ).expand()
    assert s.dims == ("case",) and s.shape == (3,)
    assert s.sweep["opening"] == pytest.approx([0.02, 0.11, 0.2])
    assert s.sweep["k_d"] == pytest.approx([1e4, 1e5, 1e6])
    assert [c.sweep_index for c in s.cases] == [(0,), (1,), (2,)]
    ints = StudyFile.parse(
        {"sweep": {"n_elements": {"start": 25, "stop": 400, "num": 5, "log": True}}}
    ).expand()
    assert ints.sweep["n_elements"] == [25, 50, 100, 200, 400]
    assert all(isinstance(v, int) for v in ints.sweep["n_elements"])
    # an integer key that may be null rounds too (it was taken for a float key)
    ref = StudyFile.parse(
        {"sweep": {"reference_elements": {"start": 10, "stop": 100, "num": 3}}}
    ).expand()
    assert ref.sweep["reference_elements"] == [10, 55, 100]


def test_base_from_case_file_and_output(tmp_path):
    (tmp_path / "base.yaml").write_text("n_elements: 30\nopening: 0.087\n")
    p = write_study(tmp_path, "st", {"base": "base.yaml", "sweep": {"n": [1]}, "output": "out"})
    s = load_study(p)
    assert s.cases[0].case.n_elements == 30 and s.cases[0].case.opening == 0.087
    assert s.output == tmp_path / "out"
    assert s.text == p.read_text()
    # rebuilt from what the case files store
    again = from_definition(json.loads(s.definition_json()), output=s.output)
    assert [c.hash for c in again.cases] == [c.hash for c in s.cases]


def test_metadata_key(tmp_path):
    meta = {"license": "CC-BY-4.0", "creator_name": "A. Tester"}
    p = write_study(tmp_path, "m", {"sweep": {"n": [1]}, "metadata": meta})
    s = load_study(p)
    assert s.metadata == meta
    # stored with the definition; definitions of 0.1.0 have none
    assert from_definition(json.loads(s.definition_json()), output=s.output).metadata == meta
    old = {k: v for k, v in s.definition().items() if k != "metadata"}
    assert from_definition(old, output=s.output).metadata == {}
    assert load_study(write_study(tmp_path, "none", "sweep: {n: [1]}\n")).metadata == {}


def test_case_hash_is_sha256_of_resolved_case():
    import hashlib

    a = Case.parse({"n": 1})
    b = Case.parse({"n": 1.0, "k_contact": 9.21e5})  # k_contact resolved to k_c: same case
    assert case_hash(a) == case_hash(b)
    assert case_hash(a) == hashlib.sha256(case_json(a).encode()).hexdigest()[:16]
    assert json.loads(case_json(a)) == a.resolved()
    assert case_hash(Case.parse({"n": 0.5})) != case_hash(a)


def test_cost_model_orders_expensive_first():
    cheap = Case.parse({"n_elements": 25, "n": 1})
    assert estimated_cost(Case.parse({"n_elements": 400})) > estimated_cost(cheap)
    assert estimated_cost(Case.parse({"n_elements": 25, "n": 0})) > estimated_cost(cheap)
    assert estimated_cost(Case.parse({"n_elements": 25, "t_end": 1.4})) > estimated_cost(
        Case.parse({"n_elements": 25, "t_end": 0.7})
    )


def test_slices_partition_the_study():
    s = StudyFile.parse(
        {"sweep": {"n": [0, 0.25, 0.5, 0.75, 1], "n_elements": [25, 50, 100]}}
    ).expand()
    for m in (1, 2, 3, 7):
        parts = [s.slice(k, m) for k in range(1, m + 1)]
        idx = sorted(c.index for p in parts for c in p)
        assert idx == list(range(len(s.cases)))
    costs = [sum(c.cost for c in s.slice(k, 2)) for k in (1, 2)]
    assert max(costs) / min(costs) < 1.5  # balanced by estimated cost
    assert parse_slice("2/4") == (2, 4)
    for bad in ("0/3", "4/3", "x", "1-3"):
        with pytest.raises(InputError):
            parse_slice(bad)


BAD = {
    "not_a_mapping": ("- n: 1\n", "expected a mapping"),
    "unknown_top_key": ("sweep: {n: [1]}\nsweeps: {n: [1]}\n", "key 'sweeps': unknown key"),
    "no_sweep": ("base: {n: 1}\n", "sweep"),
    "empty_sweep": ("sweep: {}\n", "sweep"),
    "unknown_case_key": ("sweep: {nn: [1]}\n", "key 'sweep.nn': unknown key"),
    "empty_list": ("sweep: {n: []}\n", "key 'sweep.n': value []"),
    "range_without_num": ("sweep: {n: {start: 0, stop: 1}}\n", "missing 'num'"),
    "range_num_zero": (
        "sweep: {n: {start: 0, stop: 1, num: 0}}\n",
        "key 'sweep.n.num': value 0 is not allowed: must be >= 1",
    ),
    "range_num_float": (
        "sweep: {n: {start: 0, stop: 1, num: 2.5}}\n",
        "key 'sweep.n.num': value 2.5 is not allowed: must be an integer",
    ),
    "range_bad_key": (
        "sweep: {n: {start: 0, stop: 1, num: 3, step: 1}}\n",
        "key 'sweep.n.step': unknown key (value 1); allowed keys: start, stop, num, log",
    ),
    "log_non_positive": (
        "sweep: {k_d: {start: 0, stop: 1e6, num: 3, log: true}}\n",
        "log: true needs",
    ),
    "value_out_of_range": (
        "sweep: {n: [0.5, 1.5]}\n",
        "key 'n': value 1.5 is not allowed: must be <= 1",
    ),
    "wrong_type": ("sweep: {n_elements: [20, 2.5]}\n", "key 'n_elements': value 2.5"),
    "nested_value": ("sweep: {n: [[0, 1]]}\n", "sweep values must be numbers or strings"),
    "null_value": ("sweep: {max_wall: [null, 10]}\n", "value None is not allowed"),
    "bad_combine": ("sweep: {n: [1]}\ncombine: cartesian\n", "key 'combine': value 'cartesian'"),
    "zip_unequal": ("sweep: {n: [0, 1], opening: [0.045]}\ncombine: zip\n", "equal length"),
    "duplicate_case": ("sweep: {n: [1, 1.0]}\n", "repeats case"),
    "bad_base_value": ("base: {opening: 2.0}\nsweep: {n: [1]}\n", "key 'base.opening': value 2.0"),
    "base_file_missing": ("base: nowhere.yaml\nsweep: {n: [1]}\n", "no such file"),
    "base_unknown_key": ("base: {lenght: 1}\nsweep: {n: [1]}\n", "unknown key"),
    "sweep_petsc": ("sweep: {petsc: [{a: 1}]}\n", "cannot be swept"),
    "range_on_text_key": ("sweep: {axial_law: {start: 0, stop: 1, num: 2}}\n", "text key"),
    "yaml_syntax": ("sweep: {n: [1, 2}\n", "YAML syntax error"),
    "sweep_scalar": (
        "sweep: {n: 3}\n",
        "key 'sweep.n': value 3 is not allowed: give a list of values or {start, stop, num}",
    ),
    "numeric_key": ("sweep: {1: [1]}\n", "key 'sweep.1': unknown key (value [1]); allowed keys: "),
    "numeric_base_key": ("base: {1: 2}\nsweep: {n: [1]}\n", "key 'base.1': value 1 is not allowed"),
    "empty_file": ("# nothing\n", "empty study file: give sweep: (case keys to lists or ranges)"),
    "metadata_not_a_mapping": (
        "sweep: {n: [1]}\nmetadata: CC-BY-4.0\n",
        "key 'metadata': value 'CC-BY-4.0' is not allowed: must be a mapping of ACDD attributes",
    ),
    "metadata_unknown_key": (
        "sweep: {n: [1]}\nmetadata: {licence: MIT}\n",
        "key 'metadata.licence': unknown key (value 'MIT'); allowed keys: summary, keywords,",
    ),
    "metadata_not_text": (
        "sweep: {n: [1]}\nmetadata: {keywords: [chain, whip]}\n",
        "key 'metadata.keywords': value ['chain', 'whip'] is not allowed: must be non-empty text",
    ),
    "metadata_reserved_key": (
        "sweep: {n: [1]}\nmetadata: {date_created: '2026-01-01'}\n",
        "key 'metadata.date_created': unknown key",
    ),
    "geometry_per_case": (
        "base: {n_elements: 10}\nsweep: {gap: [0.001, 0.2]}\n",
        "key 'gap': value 0.2",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_study_in_process(tmp_path, name):
    text, expect = BAD[name]
    p = write_study(tmp_path, name, text)
    with pytest.raises(InputError) as err:
        load_study(p)
    msg = str(err.value)
    assert expect in msg and "\n" not in msg and str(p) in msg


@pytest.mark.parametrize(
    "name",
    [
        "not_a_mapping",
        "unknown_case_key",
        "range_without_num",
        "value_out_of_range",
        "bad_combine",
        "zip_unequal",
        "duplicate_case",
        "base_file_missing",
        "yaml_syntax",
        "log_non_positive",
        "null_value",
    ],
)
def test_bad_study_cli_exit_2(tmp_path, capsys, name):
    # in process (the command's own exit status and stderr: test_sample's bad sample)
    text, expect = BAD[name]
    p = write_study(tmp_path, name, text)
    assert main(["sweep", str(p)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("chaints: error:") and expect in lines[0], err
    assert "Traceback" not in err
    assert not (tmp_path / name).exists()  # nothing ran


@pytest.mark.mpi
@pytest.mark.petsc
@pytest.mark.slow
def test_bad_study_under_mpi_one_message(tmp_path):
    p = write_study(tmp_path, "bad", BAD["value_out_of_range"][0])
    r = chaints("sweep", p, ranks=2)
    assert r.returncode == 2
    assert r.stderr.count("chaints: error:") == 1 and "Traceback" not in r.stderr


def test_bad_slice_exit_2(tmp_path, capsys):
    p = write_study(tmp_path, "ok", "sweep: {n: [1]}\n")
    assert main(["sweep", str(p), "--slice", "3/2"]) == 2
    err = capsys.readouterr().err
    assert "--slice" in err and "Traceback" not in err


STUDIES = Path(__file__).resolve().parents[1] / "studies"
#: what the sweeps store of each shipped study, as chaints 0.2.0 computed it before study
#: files were pydantic models (git 0815e6a): the first 16 hex digits of the sha256 of the
#: definition JSON (in every case file and study.json), the case hashes (the files' names),
#: the estimated costs (slices) and the cases' places in the sweep, in expansion order
STORED = {
    "beadcount_sweep": "0f404f88a3b93e1f",
    "n_sweep": "21228b8616a28465",
    "opening_sweep": "840a3dfcb5ef609d",
    "robustness": "d69886b489a12ff5",
    "robustness_reference": "dceb409354ef719b",
    "smoke": "767478214d9cfd8c",
}


#: the definitions stored of the shipped studies whose values numpy or scipy computes (a
#: sample's points, a log range's np.geomspace), as numpy 2.4.6 and scipy 1.17.1 made them:
#: their last bits depend on those versions (docs/studies.md), what a folder stored does not
DRAWN = json.loads((Path(__file__).parent / "data" / "drawn_definitions.json").read_text())


def test_shipped_studies_store_what_they_stored_before():
    studies = [
        p
        for p in STUDIES.glob("*.yaml")
        if {"sweep", "sample"} & set(yaml.safe_load(p.read_text()))
    ]
    assert sorted(p.stem for p in studies) == sorted(STORED)
    drawn = [p.stem for p in studies if "sample:" in p.read_text() or "log: true" in p.read_text()]
    assert sorted(DRAWN) == sorted(drawn)
    for p in studies:
        s = load_study(p)
        if p.stem in DRAWN:  # the folder's definition, whatever this numpy and scipy draw
            s = from_definition(DRAWN[p.stem], output=s.output, text=s.text)
        assert all(len(c.hash) == 16 for c in s.cases)
        stored = [  # the first 12 digits: a case's hash as chaints 0.2.0 named it
            s.definition_json(),
            [c.hash[:12] for c in s.cases],
            [c.cost.hex() for c in s.cases],
            [list(c.sweep_index) for c in s.cases],
        ]
        assert hashlib.sha256(json.dumps(stored).encode()).hexdigest()[:16] == STORED[p.stem], p
        again = from_definition(json.loads(s.definition_json()), output=s.output)
        assert [c.hash[:12] for c in again.cases] == stored[1]
    # the folder a sweep of smoke.yaml wrote with chaints 0.2.0 holds these files: their
    # names are the first 12 digits of the hashes now, so it resumes (test_bookkeeping.py)
    smoke = load_study(STUDIES / "smoke.yaml")
    assert [f"case-{c.hash[:12]}.h5" for c in smoke.cases] == [
        "case-8f054446a105.h5",
        "case-df95941114f7.h5",
        "case-e33f932f91d8.h5",
        "case-e84bdc4f82ff.h5",
    ]
    assert [c.filename for c in smoke.cases] == [f"case-{c.hash}.h5" for c in smoke.cases]


def test_shipped_studies_validate():
    root = STUDIES
    n = load_study(root / "n_sweep.yaml")
    assert n.dims == ("n", "opening") and n.shape == (5, 3)
    assert n.sweep["opening"] == [0.045, 0.087, 0.128]
    op = load_study(root / "opening_sweep.yaml")
    ratios = np.array(op.sweep["opening"]) / 1.512
    assert ratios[0] == pytest.approx(0.01) and ratios[-1] == pytest.approx(0.9)
    assert load_study(root / "beadcount_sweep.yaml").sweep["n_elements"] == [25, 50, 100, 200, 400]
    assert len(load_study(root / "smoke.yaml").cases) == 4
    for p in root.glob("*sweep*.yaml"):
        assert p.read_text().startswith("#")  # each says what question it answers
