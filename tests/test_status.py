"""`chaints status` (done, failed, remaining, core-hours) and the batch job's end time."""

from __future__ import annotations

import json
import os
import time

import pytest
from test_dataset import fake_case

from chaints.cli import main
from chaints.parallel.batchjob import end_time
from chaints.schema.study import SECONDS_PER_COST, StudyFile
from chaints.store.status import format_status, study_status


@pytest.fixture
def study(tmp_path):
    s = StudyFile.parse(
        {"base": {"n_elements": 20}, "sweep": {"n": [0.5, 1.0], "opening": [0.045, 0.087, 0.128]}},
        base_dir=tmp_path,
        name="st",
        text="sweep: ...\n",
    ).expand()
    s.output.mkdir()
    return s


def test_counts_and_core_hours(study):
    done = study.cases[:3]
    for k, sc in enumerate(done):
        fake_case(study, sc, 4, status="failed" if k == 1 else "ok", reason="max_steps 5 reached")
    st = study_status(study)
    assert (st.cases, st.ok, st.failed, st.remaining) == (6, 2, 1, 3)
    # fake cases took 0.5 s each: seconds per cost unit is the median of 0.5 / cost
    ratios = sorted(0.5 / sc.cost for sc in done)
    assert st.seconds_per_cost == pytest.approx(ratios[1], rel=1e-12) and st.calibrated_on == 3
    assert st.done_core_hours == pytest.approx(1.5 / 3600)
    left = sum(sc.cost for sc in study.cases[3:])
    assert st.remaining_core_hours == pytest.approx(left * ratios[1] / 3600, rel=1e-12)
    assert st.failures == [{"case": done[1].label(), "reason": "max_steps 5 reached"}]
    text = format_status(st)
    assert "done              3  (2 ok, 1 failed)" in text and "remaining         3" in text
    assert f"failed: {done[1].label()}: max_steps 5 reached" in text


def test_nothing_done_uses_the_built_in_rate(study, capsys):
    assert main(["status", str(study.output), "--study", str(_write(study)), "--json"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert st["remaining"] == 6 and st["ok"] == 0 and st["calibrated_on"] == 0
    assert st["seconds_per_cost"] == SECONDS_PER_COST
    want = sum(sc.cost for sc in study.cases) * SECONDS_PER_COST / 3600
    assert st["remaining_core_hours"] == pytest.approx(want, rel=1e-12)


def _write(study):
    path = study.output.parent / "st.yaml"
    path.write_text(
        "base: {n_elements: 20}\nsweep: {n: [0.5, 1.0], opening: [0.045, 0.087, 0.128]}\n"
    )
    return path


def test_status_of_a_folder_without_a_study(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["status", str(tmp_path / "empty")]) == 2
    assert "no study.json and no complete case file" in capsys.readouterr().err


def test_end_time_from_the_environment_and_from_slurm(tmp_path, monkeypatch):
    monkeypatch.delenv("SLURM_JOB_ID", raising=False)
    monkeypatch.delenv("CHAINTS_END_TIME", raising=False)
    monkeypatch.delenv("CHAINTS_END_MARGIN", raising=False)
    assert end_time() is None
    monkeypatch.setenv("CHAINTS_END_TIME", "1000000")
    assert end_time() == 1000000 - 60
    monkeypatch.setenv("CHAINTS_END_MARGIN", "300")
    assert end_time() == 1000000 - 300
    monkeypatch.delenv("CHAINTS_END_TIME")
    # inside a Slurm job: squeue's %e (EndTime, local time)
    squeue = tmp_path / "squeue"
    squeue.write_text('#!/bin/sh\n[ "$*" = "-h -j 4242 -o %e" ] && echo 2030-01-02T03:04:05\n')
    squeue.chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("SLURM_JOB_ID", "4242")
    assert (
        end_time() == time.mktime(time.strptime("2030-01-02T03:04:05", "%Y-%m-%dT%H:%M:%S")) - 300
    )
    squeue.write_text("#!/bin/sh\necho UNLIMITED\n")  # no end known: every case runs
    assert end_time() is None
