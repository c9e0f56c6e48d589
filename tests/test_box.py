"""The parameter box (chaints.schema.box): inside the schema's limits, one line per key outside it,
a warning from `chaints run` and one summary line per key from `chaints sweep`."""

from __future__ import annotations

import pytest
import yaml

from chaints.errors import InputError
from chaints.schema.box import BOX, RUN_CONTROL, box_summary, outside_box
from chaints.schema.case import Case
from chaints.schema.study import NOT_SWEEPABLE, StudyFile, key_kind

from _sweeputil import chaints, write_study

SMALL = {"n_elements": 20, "t_end": 0.6, "stop_after_fall": 0.005, "fps": 500}


def corner(key: str, value: float) -> Case:
    """A default case with ``key`` at ``value`` (times its scale: opening x length, gap x l0;
    reference_elements: at NE = reference_elements, no rescaling)."""
    extra = {"reference_elements": {"n_elements": value}}.get(key, {})
    if BOX[key].scale:
        value *= getattr(Case.parse(extra), BOX[key].scale)
    return Case.parse({**extra, key: value})


def test_every_numeric_key_has_a_box_or_is_run_control():
    numeric = {k for k in Case.model_fields if k not in NOT_SWEEPABLE and key_kind(k) != "str"}
    assert set(BOX) | set(RUN_CONTROL) == numeric
    assert not set(BOX) & set(RUN_CONTROL)


@pytest.mark.parametrize("key", sorted(BOX))
def test_the_box_is_inside_the_schemas_limits_and_its_corners_give_no_line(key):
    b = BOX[key]
    assert b.low < b.high and b.why_low and b.why_high
    for v in (b.low, b.high):
        case = corner(key, int(v) if key_kind(key) == "int" else float(v))  # schema accepts it
        assert outside_box(case) == [], (key, v)


def test_the_defaults_and_the_papers_cases_are_inside():
    for opening in (0.045, 0.087, 0.128):
        assert outside_box(Case(opening=opening)) == []
    assert outside_box(Case(n_elements=400, reference_elements=100)) == []


def outside_cases(key: str) -> list[tuple[float, Case]]:
    """(value, case) just outside the box on either side, where the schema still takes it
    (at the corner's NE, else at the default NE = 100)."""
    b = BOX[key]
    if key_kind(key) == "int":
        candidates = [b.low - 1, b.high + 1]
    else:
        high = b.high * (1.1 if b.scale else 2)  # gap: 0.88 l0 is still a valid play
        candidates = [b.low / 2, high] if b.low > 0 else [high]
    out = []
    for v in candidates:
        for make in (
            corner,
            lambda k, x: Case.parse({k: x * Case().length if k == "opening" else x}),
        ):
            try:
                out.append((v, make(key, v)))
                break
            except InputError:
                continue
    return out


@pytest.mark.parametrize("key", sorted(BOX))
def test_a_value_outside_gives_one_line_naming_key_value_and_range(key):
    cases = outside_cases(key)
    # n: the box is the schema's whole range; opening: its high end is beyond length
    assert len(cases) == {"n": 0, "opening": 1}.get(key, 2 if BOX[key].low > 0 else 1), key
    b = BOX[key]
    for v, case in cases:
        # reference_elements 5 at NE = 5 leaves n_elements too: the line of the key
        lines = [x for x in outside_box(case) if x.startswith(f"key '{key}'")]
        assert len(lines) == 1, outside_box(case)
        shown = getattr(case, key)
        assert lines[0].startswith(f"key '{key}': value {shown!r} is outside the documented box [")
        assert f"{b.low:g}, {b.high:g}]" in lines[0]
        assert (b.why_low if v < b.low else b.why_high) in lines[0]
        assert lines[0].endswith('results there are not promised (docs/model.md, "Parameter box")')


def test_the_rescaled_keys_are_checked_per_element():
    # k_c 5e7 given for a 100-element chain is 2e8 N/m per element at NE = 400
    case = Case(n_elements=400, reference_elements=100, k_c=5e7)
    assert outside_box(Case(k_c=5e7)) == []
    (line,) = outside_box(case)
    assert line.startswith(
        "key 'k_c' (per element, rescaled by reference_elements): value 200000000.0 is outside"
    )
    # k_contact unset follows k_c and is not reported twice; set, it is checked on its own
    assert len(outside_box(case.replace(k_contact=1e4))) == 1
    assert len(outside_box(case.replace(k_contact=1e9))) == 2


def test_the_summary_counts_cases_and_gives_the_range_of_their_values():
    study = StudyFile.parse(
        {"base": {"n_elements": 20}, "sweep": {"eps": [1e-6, 1e-5, 1e-3], "n": [0.0, 1.0]}}
    ).expand()
    (line,) = box_summary(study.cases, study.sweep)
    assert line == (
        "4 of 6 cases have key 'eps' outside the documented box [0.0001, 0.1] "
        "(values 1e-06 to 1e-05); results there are not promised "
        '(docs/model.md, "Parameter box")'
    )
    # a base value outside: every case, checked once
    study = StudyFile.parse({"base": {"k_d": 0.0}, "sweep": {"n": [0.0, 0.5, 1.0]}}).expand()
    (line,) = box_summary(study.cases, study.sweep)
    assert line.startswith(
        "3 of 3 cases have key 'k_d' outside the documented box [10000, 1e+08] N"
    )
    assert "(value 0.0)" in line
    inside = StudyFile.parse({"sweep": {"opening": [0.045, 0.087]}}).expand()
    assert box_summary(inside.cases, inside.sweep) == []


def test_the_summary_follows_the_opening_with_the_length():
    study = StudyFile.parse(
        {"sweep": {"length": [0.5, 1.512], "opening": [0.49, 1.0]}, "combine": "zip"}
    ).expand()
    (line,) = box_summary(study.cases, study.sweep)
    assert line.startswith("1 of 2 cases have key 'opening' outside the documented box")
    assert "[0.005, 0.95] x length" in line and "(value 0.49)" in line


@pytest.mark.petsc
@pytest.mark.slow
def test_run_warns_on_stderr_and_still_runs(tmp_path):
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump({**SMALL, "eps": 1e-5}))  # n = 1: eps does not matter
    r = chaints("run", case, "-o", tmp_path / "case.h5")
    assert r.returncode == 0, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"chaints: warning: {case}: key 'eps': value 1e-05 is outside")
    assert ": ok" in r.stdout
    inside = tmp_path / "inside.yaml"
    inside.write_text(yaml.safe_dump(SMALL))
    r = chaints("run", inside, "-o", tmp_path / "inside.h5")
    assert r.returncode == 0 and r.stderr == ""


@pytest.mark.petsc
@pytest.mark.slow
def test_sweep_prints_one_summary_line_per_key_before_it_runs(tmp_path):
    study = write_study(
        tmp_path,
        "outside",
        {"base": {**SMALL, "eps": 1e-5}, "sweep": {"c_c": [1e-5, 1e-3]}, "output": "out"},
    )
    r = chaints("sweep", study, "--no-progress")
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stderr.splitlines() if "warning" in x]
    tail = 'results there are not promised (docs/model.md, "Parameter box")'
    assert lines == [  # in the box's order
        "chaints: warning: outside: 1 of 2 cases have key 'c_c' outside the documented box "
        f"[0.0003, 0.1] N m/rad (value 1e-05); {tail}",
        "chaints: warning: outside: 2 of 2 cases have key 'eps' outside the documented box "
        f"[0.0001, 0.1] (value 1e-05); {tail}",
    ]
    start = r.stderr.splitlines()[0]
    assert start.startswith("chaints sweep outside: 2 cases")
