"""``jaxhinf campaign watch``: a whole campaign driven by one process while the test is the rig,
killed with SIGKILL twice and restarted, ends byte for byte where the step-by-step campaign
(next, simulate, tell) ends; while it runs a second watch or tell is refused; a refused record
is logged once, left in place, and a new version of it is taken; a record written in place is
taken once complete; --timeout and SIGTERM end it cleanly."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from _campaign_steps import DT, cli, files_digest, ok, small_plant, step

import jaxhinf as jh
from jaxhinf._campaign._watch import LOG, watch

NOISE, RIG_SEED = 1e-3, 3
#: watch's own files: its log, and the lock it holds (neither is the campaign's state)
NOT_STATE = {LOG, ".lock"}


def _state_digest(directory) -> dict:
    return {k: v for k, v in files_digest(directory).items() if k not in NOT_STATE}


class Rig(threading.Thread):
    """The rig of the documented loop: wait for excitations/exc-K, apply it (the simulated
    rig), write records/rec-K atomically (``CampaignRig.answer`` renames into place), K + 1."""

    def __init__(self, directory, plant, first=1):
        super().__init__(daemon=True)
        self.directory, self.k, self.done = Path(directory), first, threading.Event()
        self.rig = jh.CampaignRig(plant, noise_std=NOISE, seed=RIG_SEED)
        self.error = None

    def run(self):
        try:
            while not self.done.is_set():
                exc = self.directory / "excitations" / f"exc-{self.k:04d}.csv"
                if not exc.exists():
                    time.sleep(0.005)
                    continue
                self.rig.answer(exc, self.directory / "records" / f"rec-{self.k:04d}.csv")
                self.k += 1
        except BaseException as err:  # seen by the test, not lost in the thread
            self.error = err


def _init(d, iterations=3, samples=256):
    ok("campaign", "init", d, "--procedure", 2, "--inputs", 2, "--outputs", 2, "--samples",
       samples, "--dt", DT, "--iterations", iterations)  # fmt: skip


def _start_watch(d, env=None):
    return subprocess.Popen([sys.executable, "-m", "jaxhinf", "campaign", "watch", str(d),
                             "--timeout", "120"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)  # fmt: skip


def _accepted(d) -> int:
    return len(list((Path(d) / "accepted").glob("rec-*.npz")))


@pytest.mark.slow
def test_watch_killed_twice_and_restarted_is_byte_identical_to_the_step_by_step_campaign(tmp_path):
    plant = small_plant()
    plant_file = tmp_path / "plant.npz"
    jh.save_system(plant_file, plant)
    base = tmp_path / "base"
    _init(base)
    shutil.copytree(base, tmp_path / "watched")  # the same campaign id for both
    shutil.copytree(base, tmp_path / "reference")
    reference, watched = tmp_path / "reference", tmp_path / "watched"
    while step(reference, plant_file, "--noise", NOISE, "--seed", RIG_SEED):
        pass
    total = _accepted(reference)
    assert total == 3 * 5

    rng = np.random.default_rng(28)
    rig = Rig(watched, jh.load_system(plant_file))
    rig.start()
    try:
        # kill 1: the crash hook SIGKILLs watch at a random write, fsync or rename of a step
        crash_at = int(rng.integers(4, 40))
        proc = _start_watch(watched, dict(os.environ, JAXHINF_CRASH_AT=str(crash_at)))
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == -signal.SIGKILL, (crash_at, proc.returncode, err)
        first = _accepted(watched)
        assert first < total
        # kill 2: SIGKILL from outside, a random time after a random number of records
        after, delay = int(rng.integers(first + 1, total - 2)), float(rng.uniform(0.0, 0.08))
        proc = _start_watch(watched)
        deadline = time.monotonic() + 300
        while _accepted(watched) < after and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.002)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == -signal.SIGKILL, (after, delay, proc.returncode, err)
        second = _accepted(watched)
        assert first < second < total, (first, second, after, delay)
        # the restart finishes the campaign
        proc = _start_watch(watched)
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, (out, err)
    finally:
        rig.done.set()
        rig.join(timeout=60)
    assert rig.error is None, rig.error
    assert "campaign finished" in out and "status     finished" in out, out
    assert "refused" not in err, err
    assert _state_digest(watched) == _state_digest(reference)  # every file, byte for byte
    assert not list(watched.rglob("*.tmp"))
    log = (watched / LOG).read_text()
    assert log.count("watch started") == 3 and log.count("campaign finished") == 1, log
    # a watch of a finished campaign says so and exits 0 at once
    rc, out, err = cli("campaign", "watch", watched)
    assert rc == 0 and "finished" in out, (rc, out, err)
    assert _state_digest(watched) == _state_digest(reference)


def _watch_in_thread(d, **options):
    """``watch`` in a thread of this process (a different open lock: flock refuses it as it
    would a second process); returns (thread, stop event, result list, err stream)."""
    import io

    stop, result, err = threading.Event(), [], io.StringIO()

    def run():
        try:
            result.append(watch(d, stop=stop, out=io.StringIO(), err=err, timeout=120, **options))
        except Exception as e:  # for the test to see
            result.append(e)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t, stop, result, err


def _wait_for(cond, what, limit=120.0):
    end = time.monotonic() + limit
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.005)


def test_a_second_watch_or_tell_is_refused_while_watch_runs_and_the_directory_is_unchanged(tmp_path):
    d = tmp_path / "c"
    _init(d, iterations=1, samples=64)
    t, stop, result, _ = _watch_in_thread(d)
    exc = d / "excitations" / "exc-0001.csv"
    _wait_for(exc.exists, exc)
    jh.CampaignRig(small_plant()).answer(exc, tmp_path / "rec-0001.csv")  # outside records/
    before = _state_digest(d)
    for argv in (("tell", d, tmp_path / "rec-0001.csv"), ("watch", d), ("next", d), ("status", d)):
        rc, out, err = cli("campaign", *argv)
        assert rc == 2 and out == "", (argv, rc, out, err)
        assert err.startswith("jaxhinf campaign: error: ") and "another jaxhinf campaign" in err, err
    assert _state_digest(d) == before
    stop.set()
    t.join(timeout=60)
    assert result[0].stopped == "stopped" and result[0].told == 0, result
    # the lock is released: the refused tell now goes through
    assert "experiment 1 accepted" in ok("campaign", "tell", d, tmp_path / "rec-0001.csv")


def test_a_refused_record_is_logged_once_left_in_place_and_its_new_version_is_taken(tmp_path):
    d = tmp_path / "c"
    _init(d, iterations=1, samples=64)
    t, stop, result, err = _watch_in_thread(d, settle=0.03)
    exc, rec = d / "excitations" / "exc-0001.csv", d / "records" / "rec-0001.csv"
    _wait_for(exc.exists, exc)
    good = tmp_path / "good.csv"
    jh.CampaignRig(small_plant()).answer(exc, good)
    bad = good.read_text().replace("# sequence: 1", "# sequence: 2")
    tmp = rec.with_name("rec-0001.csv.tmp")
    tmp.write_text(bad)
    os.replace(tmp, rec)  # renamed into place, as the rig does
    log = d / LOG
    _wait_for(lambda: "refused rec-0001" in log.read_text(), "the refusal in the log")
    time.sleep(0.3)  # ten polls: the same version is not refused again
    assert log.read_text().count("refused rec-0001.csv: a record of experiment 2") == 1, log.read_text()
    assert err.getvalue().count("refused rec-0001.csv: ") == 1, err.getvalue()
    assert "experiment 2, not asked for yet" in err.getvalue(), err.getvalue()
    assert rec.read_text() == bad  # left for the user
    assert not list((d / "accepted").iterdir())
    shutil.copy(good, tmp)
    os.replace(tmp, rec)  # the user (or the rig) puts a good record in its place
    _wait_for(lambda: _accepted(d) == 1, "the good record accepted")
    stop.set()
    t.join(timeout=60)
    assert result[0].told == 1 and result[0].refused == 1, result
    assert "accepted rec-0001.csv" in log.read_text()


def test_an_error_that_is_not_the_records_ends_the_watch(tmp_path):
    d = tmp_path / "c"
    _init(d, iterations=1, samples=64)
    t, _, result, err = _watch_in_thread(d)
    exc = d / "excitations" / "exc-0001.csv"
    _wait_for(exc.exists, exc)
    (d / "state.npz").write_bytes(b"not a state")  # not the record's fault: waiting would not help
    jh.CampaignRig(small_plant()).answer(exc, d / "records" / "rec-0001.csv")
    t.join(timeout=60)
    assert isinstance(result[0], jh.InputError) and "state.npz" in str(result[0]), result
    assert "refused" not in err.getvalue()


def test_a_record_written_in_place_is_taken_once_complete(tmp_path):
    d = tmp_path / "c"
    _init(d, iterations=1, samples=64)
    t, stop, result, err = _watch_in_thread(d, settle=0.25)
    exc, rec = d / "excitations" / "exc-0001.csv", d / "records" / "rec-0001.csv"
    _wait_for(exc.exists, exc)
    good = tmp_path / "good.csv"
    jh.CampaignRig(small_plant()).answer(exc, good)
    data = good.read_bytes()
    with open(rec, "wb") as f:  # a DAQ that writes its file in place, a line at a time
        for line in data.splitlines(keepends=True):
            f.write(line)
            f.flush()
            time.sleep(0.002)
    _wait_for(lambda: _accepted(d) == 1, "the record accepted")
    stop.set()
    t.join(timeout=60)
    assert result[0].told == 1 and result[0].refused == 0, (result, err.getvalue())


@pytest.mark.slow
def test_watch_gives_up_after_timeout_and_stops_cleanly_on_sigterm(tmp_path):
    d = tmp_path / "c"
    _init(d, iterations=1, samples=64)
    rc, out, err = cli("campaign", "watch", d, "--timeout", 0.2)
    assert rc == 3 and "no record accepted for 0.2 s" in err, (rc, out, err)
    assert "experiment 1: apply" in out
    proc = subprocess.Popen([sys.executable, "-m", "jaxhinf", "campaign", "watch", str(d)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for(lambda: "watch started" in (d / LOG).read_text().split("timeout")[-1], "the start")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, (proc.returncode, out, err)
    assert err.strip().splitlines()[-1].startswith("jaxhinf campaign watch: stopped by signal"), err
    assert "Traceback" not in err
    assert "experiment 1 (" in ok("campaign", "next", d)  # the lock was released


def _documented_rig_loop() -> str:
    """The five-line rig loop of docs/concepts/cli.rst (the block after 'needs no Python')."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "concepts" / "cli.rst").read_text()
    block = text.split("The rig's side needs no Python", 1)[1].split("::\n\n", 1)[1]
    lines = []
    for line in block.splitlines():
        if line and not line.startswith("      "):
            break
        lines.append(line[6:])
    loop = "\n".join(lines).strip()
    assert len(loop.splitlines()) == 5, loop
    return loop


@pytest.mark.slow
def test_the_documented_five_line_rig_loop_drives_watch_without_python(tmp_path):
    """The loop as documented, with a DAQ tool in awk (y1 = 2 u1, y2 = u2 / 2: a static plant,
    so the record is the excitation scaled), drives a whole campaign through watch."""
    d = tmp_path / "run1"
    _init(d, iterations=1, samples=64)
    daq = tmp_path / "daq_run"
    daq.write_text("#!/bin/sh\nawk -F, '/^#/ {next} !h {print \"y1,y2\"; h=1; next} "
                   "{printf \"%.17g,%.17g\\n\", 2*$1, $2/2}' \"$1\"\n")  # fmt: skip
    daq.chmod(0o755)
    loop = _documented_rig_loop().replace("d=run1;", f"d='{d}';", 1)
    assert f"d='{d}';" in loop
    env = dict(os.environ, PATH=f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    rig = subprocess.Popen(["sh", "-c", loop], env=env, start_new_session=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        t, _, result, err = _watch_in_thread(d)
        t.join(timeout=300)
    finally:
        os.killpg(rig.pid, signal.SIGTERM)  # the loop we started: it does not end by itself
        _, rig_err = rig.communicate(timeout=60)
    assert result and result[0].finished and result[0].told == 5, (result, err.getvalue(), rig_err)
    assert result[0].refused == 0, err.getvalue()
    y = jh.Campaign(d).accepted_records()  # (5, 2, 64)
    for k in range(1, 6):  # the static plant's answer to each excitation, exactly (x2, /2)
        rows = [ln for ln in (d / "excitations" / f"exc-{k:04d}.csv").read_text().splitlines()
                if not ln.startswith("#")][1:]  # the samples, after the column row  # fmt: skip
        u = np.array([[float(v) for v in ln.split(",")] for ln in rows]).T
        np.testing.assert_array_equal(y[k - 1], [2 * u[0], u[1] / 2])
