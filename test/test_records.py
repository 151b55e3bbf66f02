"""Nothing lost: onejoc-feed and onejoc-campaign journal each part's record as soon as it is known
(records.jsonl), and a run stopped early (Ctrl-C, an exception, a node that exited) keeps the parts done and says
where it stopped.

The feeds are fakes (a record per part, a few ms each) so that the interruption is what is tested: a campaign
interrupted in process (KeyboardInterrupt, an exception from a feed), a campaign process with a worker pool sent
a real SIGINT, onejoc-feed's part loop interrupted and stopped by a node that exited, and a journal cut short by
a kill.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path

import pytest

from onejoc_ros.execution import campaign as campaign_mod
from onejoc_ros.stack.feed import FeedJob, FeedJobError, FeedRecord
from onejoc_ros.stack.records import RECORDS, RecordLog, read_records, sigint_deferred, stopped_text

SCHEMA = set(asdict(FeedRecord(index=0, initial_pose=(0.0, 0.0, 0.0)))) - {"trace"}


def fake_record(i: int, success: bool = True) -> FeedRecord:
    return FeedRecord(index=i, initial_pose=(0.1 + 0.01 * i, 0.32, 0.1 * i), outcome="succeeded" if success else
                      "aborted", success=success, feed_time=20.0 + i, wall_time=0.01, code="fed" if success else
                      "off_plan", judgement="ok" if success else "radius 130 mm, goal 150 mm",
                      trace={"t": [0.0], "x": [0.1], "y": [0.0], "theta": [0.0], "fence_t": [0.0], "q": [0.0]})


def fake_feed_result(i: int, success: bool = True) -> dict:
    return {"record": fake_record(i, success), "sim_time": 21.0 + i, "cpu_time": 0.01, "frames": 0, "plans": 1,
            "plan_wall": 0.0, "vision_wall": 0.0, "goal": (1, 0.15), "logs": ["a log line"], "pid": os.getpid()}


@pytest.fixture
def fake_campaign(monkeypatch):
    """onejoc-campaign with feeds that take no time: feed ``stop_at`` raises ``error``."""
    state = {"stop_at": None, "error": KeyboardInterrupt()}

    def run_feed(setup, index):
        if index == state["stop_at"]:
            raise state["error"]
        return fake_feed_result(index, success=index % 3 != 1)

    monkeypatch.setattr(campaign_mod, "run_feed", run_feed)
    monkeypatch.setattr(campaign_mod, "_prepare", lambda setup: {})
    monkeypatch.setattr(campaign_mod, "plan_in_process", lambda setup, request: None)
    return state


def check_journal(out: Path, done: int, total: int) -> tuple[list[dict], dict]:
    start, parts, last = read_records(out / RECORDS)
    assert start["total"] == total and start["mode"] in ("sensor_based", "sensorless")
    assert len(parts) == done
    for i, p in enumerate(parts):
        assert SCHEMA <= set(p) <= SCHEMA | {"log"}
        assert p["index"] == i and p["initial_pose"] == pytest.approx(list(fake_record(i).initial_pose))
        assert p["success"] == (p["code"] == "fed")
    return parts, last


@pytest.mark.parametrize("mode", ["sensor_based", "sensorless"])
def test_an_interrupted_campaign_keeps_the_feeds_done_and_says_where_it_stopped(tmp_path, fake_campaign, mode,
                                                                               capsys):
    fake_campaign["stop_at"] = 4
    rc = campaign_mod.main(["--mode", mode, "--parts", "9", "--out", str(tmp_path), "--no-plots"])
    assert rc == 130
    err = capsys.readouterr().err
    assert "interrupted after part 4 of 9" in err and str(tmp_path / RECORDS) in err
    parts, last = check_journal(tmp_path, 4, 9)
    assert last["kind"] == "stopped" and last["reason"] == "interrupted" and last["after"] == 3
    assert last["text"] == "interrupted after part 4 of 9"
    assert [p["log"] for p in parts if not p["success"]] == [["a log line"]]     # failed feeds keep the core's log
    data = json.loads((tmp_path / "summary.json").read_text())
    s = data["summary"]
    assert s["complete"] is False and s["stopped"] == last["text"]
    assert s["parts"] == 4 and s["succeeded"] == 3 and s["failures"] == {"off_plan": 1}
    assert [p["index"] for p in data["parts"]] == [0, 1, 2, 3]


def test_a_feed_that_raises_stops_the_campaign_with_the_feeds_before_it_and_the_traceback(tmp_path, fake_campaign,
                                                                                          capsys):
    fake_campaign["stop_at"], fake_campaign["error"] = 2, ZeroDivisionError("a bug in a feed")
    assert campaign_mod.main(["--mode", "sensorless", "--parts", "5", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "stopped by an error after part 2 of 5: ZeroDivisionError: a bug in a feed" in err
    _, last = check_journal(tmp_path, 2, 5)
    assert last["reason"] == "error" and "ZeroDivisionError" in last["error"] and "run_feed" in last["error"]
    assert json.loads((tmp_path / "summary.json").read_text())["summary"]["parts"] == 2


def test_a_whole_campaign_ends_its_journal_and_its_summary_says_complete(tmp_path, fake_campaign):
    summary = campaign_mod.Campaign(mode="sensorless", parts=4, out=tmp_path, progress=False, plots=False).run()
    _, last = check_journal(tmp_path, 4, 4)
    assert last == {"kind": "end", "done": 4, "total": 4}
    assert summary["complete"] is True and summary["records"] == str(tmp_path / RECORDS)


SCRIPT = r"""
import sys, time
from onejoc_ros.execution import campaign
sys.path.insert(0, {test_dir!r})
from test_records import fake_feed_result

def run_feed(setup, index):
    time.sleep(0.1)
    return fake_feed_result(index)

campaign.run_feed = run_feed
campaign._prepare = lambda setup: {{}}
campaign.plan_in_process = lambda setup, request: None
sys.exit(campaign.main(["--mode", "sensorless", "--parts", "400", "--jobs", "2", "--out", {out!r}, "--no-plots"]))
"""


def test_sigint_to_a_campaign_process_with_workers_keeps_every_feed_that_came_back(tmp_path):
    """A real Ctrl-C (SIGINT to the main process) while two workers feed: exit 130, the journal ends with the
    stop, and every line before it is a whole record; the summary counts the same feeds."""
    script = SCRIPT.format(test_dir=str(Path(__file__).parent), out=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            path = tmp_path / RECORDS
            if path.exists() and path.read_text().count('"kind": "part"') >= 3:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        else:
            pytest.fail("the campaign journaled no 3 feeds in 30 s")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted after part" in err and "of 400" in err and "Traceback" not in err
    start, parts, last = read_records(tmp_path / RECORDS)
    assert 3 <= len(parts) < 400 and last["kind"] == "stopped" and last["done"] == len(parts)
    assert all(SCHEMA <= set(p) for p in parts)
    assert len({p["index"] for p in parts}) == len(parts)
    s = json.loads((tmp_path / "summary.json").read_text())["summary"]
    assert s["complete"] is False and s["parts"] == len(parts) and s["stopped"] == last["text"]


def feed_job(tmp_path) -> FeedJob:
    job = FeedJob(mode="sensor_based", parts=5, out=tmp_path, echo=False)
    from onejoc_ros.cell import load_cell
    from onejoc_ros.stack.description import resolve_config_path
    job.cell = load_cell(resolve_config_path("cell_sensor_based.yaml"))
    return job


def test_onejoc_feed_journals_each_part_and_keeps_them_when_interrupted(tmp_path):
    job = feed_job(tmp_path)

    def feed(i):
        if i == 3:
            raise KeyboardInterrupt
        return fake_record(i)

    with pytest.raises(KeyboardInterrupt):
        job._feed_parts(feed, lambda: None, lambda: (1.0, 63.0, 30.0))
    assert job.stopped == "interrupted after part 3 of 5"
    _, last = check_journal(tmp_path, 3, 5)
    assert last["text"] == job.stopped
    assert sorted(p.name for p in tmp_path.glob("trace_*.json")) == ["trace_1.json", "trace_2.json", "trace_3.json"]
    s = json.loads((tmp_path / "summary.json").read_text())["summary"]
    assert s["complete"] is False and s["parts"] == 3 and s["stopped"] == job.stopped


def test_onejoc_feed_stopped_by_a_node_that_exited_keeps_the_parts_before(tmp_path):
    job = feed_job(tmp_path)
    calls = []

    def check():
        calls.append(1)
        if len(calls) == 2:
            raise FeedJobError("vision_node exited with code -11 (see out/logs)")

    with pytest.raises(FeedJobError):
        job._feed_parts(fake_record, check, lambda: (1.0, 40.0, 20.0))
    assert job.stopped.startswith("stopped by an error after part 2 of 5: FeedJobError: vision_node exited")
    _, last = check_journal(tmp_path, 2, 5)
    assert "vision_node exited" in last["error"]


def test_sigint_taken_by_another_thread_still_waits_for_the_block():
    """The kernel gives a process-directed SIGINT to any thread that does not block it; Python then raises in
    the main thread. Sent straight to another thread (as a worker pool's thread may take it), inside the block:
    the block still runs to its end, and the KeyboardInterrupt comes after it, once."""
    parked = threading.Event()
    other = threading.Thread(target=parked.wait, daemon=True)
    other.start()
    steps = []
    try:
        with pytest.raises(KeyboardInterrupt):
            with sigint_deferred():
                steps.append("written")
                signal.pthread_kill(other.ident, signal.SIGINT)
                for _ in range(1000):          # many bytecode boundaries: where a pending handler would run
                    time.sleep(0)
                steps.append("counted")
        assert steps == ["written", "counted"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is back
    finally:
        parked.set()


def test_a_journal_cut_short_by_a_kill_reads_back_to_its_last_whole_record(tmp_path):
    log = RecordLog(tmp_path, 3, mode="sensorless")
    for i in range(2):
        log.append({"index": i, "success": True})
    log.close()
    with (tmp_path / RECORDS).open("a") as f:
        f.write('{"kind": "part", "index": 2, "succ')          # the kill came mid-line
    start, parts, last = read_records(tmp_path)
    assert start == {"total": 3, "mode": "sensorless"} and [p["index"] for p in parts] == [0, 1] and last is None
    (tmp_path / RECORDS).write_text('{"kind": "start", "total": 1}\nnot json\n{"kind": "end"}\n')
    with pytest.raises(ValueError, match="line 2"):
        read_records(tmp_path)
    assert stopped_text(KeyboardInterrupt(), 0, 4) == "interrupted before the first of 4 parts"
    assert stopped_text(KeyboardInterrupt(), 3, 10, last=6) == "interrupted after part 7 of 10 (3 done)"


def test_onejoc_feed_whole_run_ends_its_journal_and_writes_a_complete_summary(tmp_path):
    job = feed_job(tmp_path)
    job.parts = 1
    records = job._feed_parts(fake_record, lambda: None, lambda: (1.0, 21.0, 10.0))
    summary = job._summary(records, 1.0, 21.0, 10.0)
    job._write(records, summary)
    _, last = check_journal(tmp_path, 1, 1)
    assert last == {"kind": "end", "done": 1, "total": 1} and job.stopped == ""
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["summary"]["complete"] is True and [p["index"] for p in data["parts"]] == [0]
    assert data["summary"]["records"] == str(tmp_path / RECORDS)
