"""Input checks before any work: every bad file, value or option is one InputError line.

The pure tests need no PETSc; the solver-option checks (``petsc``) build a TS, and the
sweep ones (``mpi``) run ``mpiexec -n 2 chaints sweep`` on files it must refuse at once.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import yaml

from chaints._util.paths import check_output_path
from chaints._util.yamlfile import MAX_DEPTH, read_yaml
from chaints.errors import InputError
from chaints.schema import study as study_module
from chaints.schema.case import MAX_FRAMES, Case, load_case
from chaints.schema.study import MAX_CASES, Study, StudyFile, key_kind, load_study

FLOAT_KEYS = [k for k in Case.model_fields if k != "petsc" and key_kind(k) == "float"]


def _write(path, text):
    path.write_text(text) if isinstance(text, str) else path.write_bytes(text)
    return path


def _error(fn, *args, **kw) -> str:
    with pytest.raises(InputError) as err:
        fn(*args, **kw)
    msg = str(err.value)
    assert "\n" not in msg
    return msg


def _study(data: dict) -> Study:
    """The study of a mapping, validated and expanded as load_study does a file's."""
    return StudyFile.parse(data).expand()


def _never(what: str):
    """A stand-in for work that must not be done: fails the test if it is called."""

    def called(*args, **kw):
        raise AssertionError(f"{what} was called")

    return called


# ---------------------------------------------------------------- finite numbers


def test_every_float_key_is_covered():
    assert {"mass", "length", "k_c", "atol", "t_end", "fps", "max_wall", "k_contact"} <= set(
        FLOAT_KEYS
    )


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan], ids=["inf", "-inf", "nan"])
@pytest.mark.parametrize("key", FLOAT_KEYS)
def test_inf_and_nan_refused_for_every_float_key(key, value):
    assert _error(Case.parse, {key: value}) == (
        f"case: key '{key}': value {value!r} is not allowed: "
        "must be a finite number (not .inf or .nan)"
    )


@pytest.mark.parametrize("text", [".inf", "-.inf", ".nan", ".NaN", ".Inf"])
def test_inf_and_nan_refused_from_a_case_file(tmp_path, text):
    path = _write(tmp_path / "c.yaml", f"fps: {text}\n")
    msg = _error(load_case, path)
    assert msg.startswith(f"{path}: key 'fps': value ")
    assert msg.endswith("is not allowed: must be a finite number (not .inf or .nan)")


def test_inf_refused_in_petsc_values():
    assert _error(Case.parse, {"petsc": {"ts_rtol": math.inf}}) == (
        "case: key 'petsc.ts_rtol': value inf is not allowed: must be text, an integer, "
        "a finite number or true/false"
    )


def test_fps_that_makes_too_many_frames_is_refused_at_once(monkeypatch):
    with monkeypatch.context() as m:  # the frames are counted, never made
        m.setattr(np, "arange", _never("np.arange"))
        m.setattr(Case, "frame_times", _never("Case.frame_times"))
        assert _error(Case.parse, {"fps": 1e12}) == (
            "case: key 'fps': value 1000000000000.0 is not allowed: with t_end 0.7 s it makes "
            f"700000000001 frames, more than {MAX_FRAMES}: lower fps or t_end"
        )
    assert len(Case.parse({"fps": 10000.0}).frame_times()) == 7001  # fine


def test_inf_in_a_sweep_is_refused(tmp_path):
    msg = _error(_study, {"sweep": {"mass": [0.03, math.inf]}})
    assert msg == (
        "study: sweep case mass=inf: key 'mass': value inf is not allowed: "
        "must be a finite number (not .inf or .nan)"
    )


# ---------------------------------------------------------------- YAML files


def test_duplicate_key_refused_with_its_line(tmp_path):
    path = _write(tmp_path / "c.yaml", "opening: 0.045\nmass: 0.03\nopening: 0.087\n")
    assert _error(load_case, path) == (
        f"{path}: duplicate key 'opening' at line 3 (first given at line 1): give each key once"
    )


def test_duplicate_key_in_a_nested_mapping(tmp_path):
    path = _write(tmp_path / "s.yaml", "sweep:\n  n: [0, 1]\n  n: [0.5]\n")
    assert _error(load_study, path) == (
        f"{path}: duplicate key 'n' at line 3 (first given at line 2): give each key once"
    )


def test_merge_keys_may_be_overridden(tmp_path):
    path = _write(tmp_path / "c.yaml", "a: &x {p: 1, q: 2}\nb:\n  <<: *x\n  p: 3\n")
    assert read_yaml(path) == {"a": {"p": 1, "q": 2}, "b": {"p": 3, "q": 2}}


def test_binary_file_refused(tmp_path):
    path = _write(tmp_path / "s.yaml", b"sweep:\n" + bytes(range(256)))
    assert _error(load_study, path) == (
        f"{path}: binary content (a NUL byte at offset 7, line 2): expected a YAML text file"
    )


def test_non_utf8_file_refused(tmp_path):
    path = _write(tmp_path / "s.yaml", "title: caf\xe9\n".encode("latin-1"))
    assert _error(load_study, path) == (
        f"{path}: not UTF-8 text (byte 0xe9 at offset 10, line 1): save the file as UTF-8"
    )


@pytest.mark.parametrize(
    "text",
    ["[" * 100_000 + "]" * 100_000, "{a: " * 100_000 + "1" + "}" * 100_000],
    ids=["lists", "mappings"],
)
def test_deep_nesting_refused(tmp_path, text):
    path = _write(tmp_path / "s.yaml", "sweep: " + text + "\n")
    assert _error(load_study, path) == (
        f"{path}: nesting deeper than {MAX_DEPTH} levels at line 1: "
        "a case, study or fit file is a few levels of mappings and lists"
    )


def test_folder_and_missing_file(tmp_path):
    assert _error(read_yaml, tmp_path) == f"{tmp_path}: is a folder, not a YAML file"
    assert _error(read_yaml, tmp_path / "no.yaml") == f"{tmp_path / 'no.yaml'}: no such file"


@pytest.mark.parametrize("text", ["", "# only a comment\n", "{}\n"])
def test_empty_case_file_refused(tmp_path, text):
    path = _write(tmp_path / "c.yaml", text)
    assert _error(load_case, path) == (
        f"{path}: empty case file: give at least one key, e.g. opening: 0.045"
    )


@pytest.mark.parametrize("base", ["", "base: {}\n"])
def test_empty_base_of_a_study_stays_allowed(tmp_path, base):
    path = _write(tmp_path / "s.yaml", base + "sweep: {n: [0, 1]}\n")
    assert len(load_study(path).cases) == 2


# ---------------------------------------------------------------- max_cases


def _seven_keys(num: int = 10) -> dict:
    keys = ["opening", "c_d", "k_d", "c_c", "eps", "n", "g"]
    return {k: {"start": 0.01, "stop": 0.02, "num": num} for k in keys}


def test_max_cases_refuses_a_1e7_product_at_once(tmp_path, monkeypatch):
    path = _write(tmp_path / "s.yaml", yaml.safe_dump({"sweep": _seven_keys()}, sort_keys=False))
    with monkeypatch.context() as m:  # refused before a single case is made
        m.setattr(study_module, "_expand", _never("the expansion"))
        m.setattr(Case, "parse", _never("Case.parse"))
        msg = _error(load_study, path)
    assert msg == (
        f"{path}: the study makes 10000000 cases (product 10 opening x 10 c_d x 10 k_d x "
        f"10 c_c x 10 eps x 10 n x 10 g), more than max_cases = {MAX_CASES}: "
        "make fewer cases, or raise the cap with max_cases: 10000000 in the study file"
    )


def test_max_cases_refuses_a_huge_range_before_making_it(monkeypatch):
    with monkeypatch.context() as m:  # no value of the range is made
        m.setattr(np, "linspace", _never("np.linspace"))
        m.setattr(np, "geomspace", _never("np.geomspace"))
        m.setattr(study_module, "_expand", _never("the expansion"))
        sweep = {"opening": {"start": 0.01, "stop": 0.02, "num": 10**12}}
        msg = _error(_study, {"sweep": sweep})
    assert msg == (
        "study: the study makes 1000000000000 cases (sweep.opening.num = 1000000000000), "
        f"more than max_cases = {MAX_CASES}: make fewer cases, or raise the cap with "
        "max_cases: 1000000000000 in the study file"
    )


def test_max_cases_refuses_a_large_sample_before_drawing_it(monkeypatch):
    spec = {"method": "random", "n": 10**7, "seed": 1, "ranges": {"n": {"min": 0, "max": 1}}}
    with monkeypatch.context() as m:  # no point is drawn
        m.setattr(study_module, "unit_sample", _never("the sampler"))
        m.setattr(np.random, "default_rng", _never("np.random.default_rng"))
        m.setattr(study_module, "_expand", _never("the expansion"))
        msg = _error(_study, {"sample": spec})
    assert msg == (
        f"study: the study makes 10000000 cases (sample.n = 10000000), more than max_cases = "
        f"{MAX_CASES}: make fewer cases, or raise the cap with max_cases: 10000000 in the "
        "study file"
    )


def test_max_cases_can_be_lowered_and_raised():
    sweep = {"n": [0, 0.5, 1], "opening": [0.045, 0.087]}
    assert _error(_study, {"sweep": sweep, "max_cases": 5}) == (
        "study: the study makes 6 cases (product 3 n x 2 opening), more than max_cases = 5: "
        "make fewer cases, or raise the cap with max_cases: 6 in the study file"
    )
    assert len(_study({"sweep": sweep, "max_cases": 6}).cases) == 6
    zipped = {"sweep": sweep | {"opening": [0.045, 0.087, 0.128]}, "combine": "zip"}
    assert "(zip of 3 values)" in _error(_study, {**zipped, "max_cases": 2})


@pytest.mark.parametrize(
    ("value", "rule"),
    [
        (0, "must be >= 1"),
        (-1, "must be >= 1"),
        (1.5, "must be an integer"),
        (True, "must be an integer"),
        ("many", "must be an integer"),
    ],
)
def test_max_cases_must_be_a_positive_integer(value, rule):
    assert _error(_study, {"sweep": {"n": [0, 1]}, "max_cases": value}) == (
        f"study: key 'max_cases': value {value!r} is not allowed: {rule}"
    )


# ---------------------------------------------------------------- output paths


def test_output_path_too_long_a_name(tmp_path):
    name = "x" * 300 + ".h5"
    msg = _error(check_output_path, tmp_path / name)
    assert "component 'xxxxxxxxxxxxxxx...xxxxxxx.h5' is 303 bytes long, more than the " in msg
    assert msg.endswith(
        f"file system allows ({os.pathconf(tmp_path, 'PC_NAME_MAX')}): use a shorter name"
    )


def test_output_path_through_a_file(tmp_path):
    (tmp_path / "afile").write_text("")
    target = tmp_path / "afile" / "sub" / "x.h5"
    assert _error(check_output_path, target).endswith(
        f": {tmp_path / 'afile'} exists and is not a folder: cannot create x.h5 inside it"
    )


def test_output_path_kinds(tmp_path):
    (tmp_path / "afile").write_text("")
    assert check_output_path(tmp_path / "new.h5") == tmp_path / "new.h5"
    assert check_output_path(tmp_path / "new" / "deeper", folder=True)
    assert check_output_path(tmp_path, folder=True) == tmp_path
    assert _error(check_output_path, tmp_path).endswith(
        f": is a folder: give a file name, e.g. {tmp_path / 'case.h5'}"
    )
    assert _error(check_output_path, tmp_path / "afile", folder=True).endswith(
        ": exists and is not a folder: give a folder"
    )
    assert _error(check_output_path, "") == (
        "output path: value '' is not allowed: give a file or folder path"
    )
    assert _error(check_output_path, "a\0b") == (
        "output path 'a\\x00b': is not allowed: contains a NUL character"
    )
    assert "bytes long (absolute), more than the file system allows" in _error(
        check_output_path, tmp_path / ("a/" * 3000 + "x")
    )


# ---------------------------------------------------------------- PETSc options


@pytest.fixture
def command_line():
    """Put options in PETSc's database as the command line would; take them out after."""
    from petsc4py import PETSc

    added: list[str] = []

    def give(*args: str) -> list[str]:
        PETSc.Options().insertString(" ".join(args))
        added.extend(a.lstrip("-") for a in args if a.startswith("-") and a[1:2].isalpha())
        return list(args)

    yield give
    for name in added:
        PETSc.Options().delValue(name)


def _check(case_kw: dict, args: list[str] = ()) -> None:
    from chaints.solver.check import check_solver_options

    check_solver_options(Case(n_elements=20, **case_kw), list(args))


@pytest.mark.petsc
def test_unknown_option_in_the_case_petsc_mapping():
    assert _error(_check, {"petsc": {"ts_typo": 3}}) == (
        "unknown PETSc option -ts_typo (given in the case's petsc: mapping); PETSc did not use it"
    )


@pytest.mark.petsc
def test_unknown_option_on_the_command_line(command_line):
    args = command_line("-ts_typo", "3")
    assert _error(_check, {}, args) == (
        "unknown PETSc option -ts_typo (given on the command line); PETSc did not use it"
    )
    args = command_line("-eq_snes_monitor", "-eq_snes_typo", "1")
    assert _error(_check, {}, args) == (
        "unknown PETSc option -eq_snes_typo (given on the command line); PETSc did not use it"
    )


@pytest.mark.petsc
def test_bad_ts_type_key():
    msg = _error(_check, {"ts_type": "nonsense"})
    assert msg.startswith(
        "key 'ts_type': value 'nonsense' is not allowed: PETSc has no such TS type; known: "
    )
    assert "arkimex, " in msg and "bdf, " in msg


@pytest.mark.petsc
def test_bad_adapt_type_in_the_case():
    assert _error(_check, {"petsc": {"ts_adapt_type": "bogus"}}) == (
        "PETSc option -ts_adapt_type (given in the case's petsc: mapping): value 'bogus' is "
        'not allowed: PETSc says: Unknown TSAdapt type "bogus" given'
    )


@pytest.mark.petsc
def test_bad_types_and_values_on_the_command_line(command_line):
    assert _error(_check, {}, command_line("-ts_type", "nonsense")) == (
        "PETSc option -ts_type (given on the command line): value 'nonsense' is not allowed: "
        "PETSc says: Unknown TS type: nonsense"
    )


@pytest.mark.petsc
@pytest.mark.parametrize(
    ("args", "why"),
    [
        (["-ts_adapt_type", "bogus"], 'Unknown TSAdapt type "bogus" given'),
        (["-pc_type", "nope"], "Unable to find requested PC type nope"),
        (["-ts_bdf_order", "abc"], "Input string abc has no integer value"),
    ],
)
def test_bad_values_name_the_option(command_line, args, why):
    msg = _error(_check, {}, command_line(*args))
    assert msg.startswith(
        f"PETSc option {args[0]} (given on the command line): value {args[1]!r} is not allowed: "
        f"PETSc says: {why}"
    )


@pytest.mark.petsc
@pytest.mark.parametrize(
    ("case_kw", "args"),
    [
        ({}, ["-ts_type", "arkimex"]),
        ({"petsc": {"ts_bdf_order": 2}}, []),
        ({}, ["-tao_type", "brgn"]),
        ({"ts_type": "rosw"}, ["-ts_rosw_type", "ra34pw2"]),
        ({"ts_type": "arkimex", "petsc": {"ts_arkimex_type": "4"}}, []),
        (
            {"petsc": {"snes_lag_jacobian": 2, "ts_adapt_dt_max": 0.01}},
            [
                *("-ts_monitor", "-snes_monitor", "-ksp_monitor", "-ts_adapt_monitor"),
                *("-ts_view", "-snes_converged_reason", "-ksp_converged_reason", "-log_view"),
                *("-options_left", "-ts_event_monitor", "-snes_linesearch_monitor"),
                *("-ts_rtol", "1e-8", "-ts_event_tol", "1e-6", "-eq_snes_monitor"),
                *("-eq_ts_monitor", "-pc_factor_mat_ordering_type", "rcm", "-malloc_dump"),
            ],
        ),
    ],
    ids=["arkimex", "bdf_order", "tao", "rosw", "arkimex_type", "monitors"],
)
def test_valid_options_pass(command_line, case_kw, args):
    from petsc4py import PETSc

    given = command_line(*args)
    before = PETSc.Options().getAll()
    _check(case_kw, given)
    assert PETSc.Options().getAll() == before  # the case's petsc: mapping is taken out again


# ---------------------------------------------------------------- under mpiexec


@pytest.mark.mpi
@pytest.mark.petsc
@pytest.mark.parametrize(
    ("content", "line"),
    [
        (b"sweep:\n" + bytes(range(256)), "binary content (a NUL byte at offset 7, line 2)"),
        (
            ("sweep: " + "[" * 100_000 + "]" * 100_000 + "\n").encode(),
            f"nesting deeper than {MAX_DEPTH} levels at line 1",
        ),
        ("title: caf\xe9\n".encode("latin-1"), "not UTF-8 text (byte 0xe9 at offset 10, line 1)"),
    ],
    ids=["binary", "deep", "latin1"],
)
@pytest.mark.slow
def test_sweep_on_two_ranks_refuses_a_bad_file_with_one_line(tmp_path, content, line):
    from _sweeputil import chaints

    path = _write(tmp_path / "bad.yaml", content)
    r = chaints("sweep", path, ranks=2)  # both ranks end: no rank waits for the other
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"chaints: error: {path}: {line}"), r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]  # nothing ran
