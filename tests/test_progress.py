"""The run's progress in a log file: plain lines, throttled, one at the end."""

import io

from mps.progress import Progress


def test_log_file_gets_throttled_lines_and_a_last_one():
    out = io.StringIO()          # not a terminal: lines, no tqdm redraws
    p = Progress(1000, label="flow", enabled=True, stream=out, log_interval_s=3600.0)
    for done in range(100, 1001, 100):
        p.update(done, "t=0.1s")
    p.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert len(lines) == 1 and lines[0].startswith("flow: 1000/1000 steps (100 %), t=0.1s")
    out = io.StringIO()
    p = Progress(1000, label="flow", enabled=True, stream=out, log_interval_s=0.0)
    for done in (250, 500):
        p.update(done)
    assert [ln.split(" steps")[0] for ln in out.getvalue().splitlines()] == ["flow: 250/1000",
                                                                           "flow: 500/1000"]
    assert "s left" in out.getvalue()


def test_off_by_default_off_a_terminal():
    out = io.StringIO()
    p = Progress(10, stream=out)
    p.update(10)
    p.close()
    assert out.getvalue() == ""


def test_a_job_log_says_how_far_a_flow_run_is(tmp_path):
    # as workflow/scripts/flow_study_run.py runs it: stderr is the job's log file
    from mps import flow_reference as FR
    from mps import study
    log = tmp_path / "job.log"
    with study.log_to(log):
        FR.run_case("column", 4.254, 250.0, 333.0, 0, 0.01, 100.0, 50.0, progress=True)
    text = log.read_text()
    assert "200/200 steps (100 %)" in text and "\r" not in text
