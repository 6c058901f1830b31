"""Nothing outside the campaign directory, refusals leave no trace, and the state is this
campaign's (issue 28, items 3-5): a planted symlink for a subdirectory or the lock is refused
with one line and the outside directory is left as it was (names and bytes); every refusal
leaves every campaign file byte-identical; an edited ``campaign.json`` or another campaign's
state is refused; a failed ``init`` leaves nothing and the retry works."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest
from _campaign_steps import DT, cli, files_digest, ok, step

import jaxhinf as jh
from jaxhinf._campaign import _campaign as campaign_module

N = 64


def _tree(directory) -> dict:
    """Every entry under ``directory``, links included (not followed), with what it holds:
    a file's sha256, a link's target, ``dir`` for a directory."""
    out = {}
    for root, dirs, files in os.walk(directory):
        for name in dirs + files:
            p = Path(root) / name
            rel = str(p.relative_to(directory))
            if p.is_symlink():
                out[rel] = "-> " + os.readlink(p)
            elif p.is_dir():
                out[rel] = "dir"
            elif not p.is_file():
                out[rel] = "special"
            else:
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _refused(pattern, *argv):
    """``jaxhinf ARGV`` is refused with exit 2 and one line matching ``pattern``."""
    rc, out, err = cli(*argv)
    lines = err.strip().splitlines()
    assert rc == 2 and out == "" and len(lines) == 1, (argv, rc, out, err)
    assert lines[0].startswith("jaxhinf ") and re.search(pattern, lines[0]), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A SISO campaign that waits for experiment 2 (its excitation written, the rig's record
    of it in records/), a second campaign of the same description, and the plant."""
    tmp = tmp_path_factory.mktemp("safety")
    jh.save_system(tmp / "g.npz", jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=DT))
    for name in ("c", "other"):
        ok("campaign", "init", tmp / name, "--procedure", 1, "--inputs", 1, "--outputs", 1,
           "--samples", N, "--dt", DT, "--iterations", 4)  # fmt: skip
        assert step(tmp / name, tmp / "g.npz")
        ok("campaign", "next", tmp / name)
        ok("campaign", "simulate", tmp / name, "--plant", tmp / "g.npz")
    return tmp


@pytest.fixture
def campaign(made, tmp_path):
    """A fresh copy of the campaign (the same id) and an outside directory with files a
    careless clean-up would remove, one of them named as the campaign's own temporaries."""
    d = tmp_path / "c"
    shutil.copytree(made / "c", d, symlinks=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("not the campaign's\n")
    (outside / ".notes.tmp").write_text("a user's temporary file\n")
    (outside / ".exc-0002.csv.abcd1234.tmp").write_text("named like a campaign temporary\n")
    (outside / ".rec-0002.npz.abcd1234.tmp").write_text("named like a campaign temporary\n")
    return d, outside, made / "g.npz"


def _commands(d, plant):
    record = d / "records" / "rec-0002.csv"
    return [
        ("campaign", "next", d),
        ("campaign", "simulate", d, "--plant", plant),
        ("campaign", "tell", d, record),
        ("campaign", "status", d, "--plot", d.parent / "plot.png"),
        ("campaign", "report", d, "--out", d.parent),
    ]


@pytest.mark.parametrize("sub", ["excitations", "records", "accepted"])
def test_a_symlinked_subdirectory_is_refused_and_nothing_outside_changes(campaign, sub):
    d, outside, plant = campaign
    (outside / "rec-0002.csv").write_bytes((d / "records" / "rec-0002.csv").read_bytes())
    for f in (d / sub).iterdir():  # the outside directory holds what the link replaces
        shutil.copy2(f, outside / f.name)
    shutil.rmtree(d / sub)
    (d / sub).symlink_to(outside, target_is_directory=True)
    before, before_outside = _tree(d), _tree(outside)
    for argv in _commands(d, plant):
        _refused(rf"{re.escape(str(d / sub))}: a symbolic link", *argv)
        assert _tree(outside) == before_outside, argv
        assert _tree(d) == before, argv
    with pytest.raises(jh.InputError, match="a symbolic link"):
        jh.Campaign(d)
    assert not (d.parent / "plot.png").exists() and not (d.parent / "report.md").exists()


@pytest.mark.parametrize("target", ["missing", "existing"])
def test_a_symlinked_lock_is_refused_and_its_target_neither_made_nor_changed(campaign, target):
    d, outside, plant = campaign
    (d / ".lock").unlink()
    aim = outside / ("lock-target" if target == "missing" else "keep.txt")
    (d / ".lock").symlink_to(aim)
    before, before_outside = _tree(d), _tree(outside)
    for argv in _commands(d, plant):
        _refused(rf"{re.escape(str(d / '.lock'))}: a symbolic link", *argv)
        assert _tree(outside) == before_outside, argv
        assert _tree(d) == before, argv
    assert not (outside / "lock-target").exists()
    # init refuses the directory too (it is not empty); an empty one with a planted lock link
    e = d.parent / "e"
    e.mkdir()
    (e / ".lock").symlink_to(outside / "lock-target")
    _refused(r"\.lock: a symbolic link", "campaign", "init", e, "--procedure", 1, "--inputs", 1,
             "--outputs", 1, "--samples", N, "--dt", DT)  # fmt: skip
    assert _tree(e) == {".lock": f"-> {outside / 'lock-target'}"}
    assert _tree(outside) == before_outside


@pytest.mark.parametrize("name", ["campaign.json", "state.npz"])
def test_a_symlinked_campaign_file_is_not_followed(campaign, made, name):
    d, _, _ = campaign
    (d / name).unlink()
    (d / name).symlink_to(made / "c" / name)  # the very same bytes, through a link
    before = _tree(d)
    _refused(rf"{re.escape(str(d / name))}: a symbolic link", "campaign", "next", d)
    _refused(rf"{re.escape(str(d / name))}: a symbolic link", "campaign", "status", d)
    assert _tree(d) == before


def test_only_the_campaigns_own_stale_temporaries_are_removed_and_only_by_a_write(campaign):
    d, _, _ = campaign
    ours = [d / ".state.npz.x7k2m9q_.tmp", d / "excitations" / ".exc-0002.csv.abcd1234.tmp",
            d / "accepted" / ".rec-0001.npz.zz99yy88.tmp"]  # fmt: skip
    theirs = [d / ".notes.tmp", d / "excitations" / "mine.tmp", d / ".state.npz.tmp",
              d / "records" / ".rec-0002.csv.abcd1234.tmp", d / "accepted" / ".x.npz.ab.tmp"]  # fmt: skip
    for f in ours + theirs:
        f.write_text("left by someone\n")
    bad = d.parent / "short.csv"
    bad.write_text((d / "records" / "rec-0002.csv").read_text().rsplit("\n", 2)[0] + "\n")
    before = files_digest(d)
    _refused(r"has 63 samples", "campaign", "tell", d, bad)
    assert files_digest(d) == before  # a refusal cleans nothing either
    ok("campaign", "next", d)
    assert not any(f.exists() for f in ours)
    assert all(f.read_text() == "left by someone\n" for f in theirs)


EDITS = {
    "N": lambda s: s | {"N": N + 1},
    "method": lambda s: s | {"method": "lanczos"},
    "n_iter": lambda s: s | {"n_iter": 7},
    "procedure": lambda s: s | {"procedure": 4, "excitation_channels": ["r1"]},
    "seed": lambda s: s | {"seed": 1},
}


@pytest.mark.parametrize("field", list(EDITS))
def test_an_edited_description_is_refused_and_nothing_changes(campaign, field):
    d, _, plant = campaign
    original = (d / "campaign.json").read_bytes()
    spec = json.loads(original)
    (d / "campaign.json").write_text(json.dumps(EDITS[field](spec), indent=2) + "\n")
    before = files_digest(d)
    pattern = rf"{re.escape(str(d / 'campaign.json'))}: changed since init"
    for argv in _commands(d, plant):  # the short record of the issue: tell refuses the edit
        _refused(pattern, *argv)
        assert files_digest(d) == before, argv
    with pytest.raises(jh.InputError, match="changed since init"):
        jh.Campaign(d).iteration()
    # the same description re-indented is the same description; restored, the campaign goes on
    (d / "campaign.json").write_text(json.dumps(spec, indent=4))
    assert "experiment 2" in ok("campaign", "next", d)
    (d / "campaign.json").write_bytes(original)
    assert "experiment 2 accepted" in ok("campaign", "tell", d, d / "records" / "rec-0002.csv")


def test_a_state_from_another_campaign_or_without_an_id_is_refused(campaign, made):
    d, _, plant = campaign
    other_id = json.loads((made / "other" / "campaign.json").read_text())["id"]
    shutil.copy(made / "other" / "state.npz", d / "state.npz")
    before = files_digest(d)
    pattern = rf"{re.escape(str(d / 'state.npz'))}: the state of campaign '{other_id}', not of"
    for argv in _commands(d, plant):
        _refused(pattern, *argv)
        assert files_digest(d) == before, argv
    # a state saved without the campaign's labels (by the library, from scratch)
    jh.PowerIteration(1, 1, N, n_iter=4, dt=DT, key=jax.random.PRNGKey(0)).save(d / "state.npz")
    _refused(r"state\.npz: carries no campaign id", "campaign", "next", d)
    # this campaign's id but the hash of another description: the mismatch names campaign.json
    est = jh.PowerIteration.load(made / "c" / "state.npz")
    est.save(d / "state.npz", meta=est.meta | {"spec_sha256": "0" * 64})
    _refused(r"campaign\.json: changed since init \(its hash is not the one in state\.npz\)",
             "campaign", "status", d)  # fmt: skip
    shutil.copy(made / "c" / "state.npz", d / "state.npz")
    assert "experiment 2 accepted" in ok("campaign", "tell", d, d / "records" / "rec-0002.csv")


def test_a_multisine_campaigns_progress_carries_its_id_and_hash(tmp_path):
    for name in ("m", "n"):
        ok("campaign", "init", tmp_path / name, "--design", "multisine", "--inputs", 1,
           "--outputs", 1, "--samples", 32, "--dt", DT, "--lines", "1:8")  # fmt: skip
    progress = json.loads((tmp_path / "m" / "progress.json").read_text())
    spec = jh.CampaignSpec.from_json((tmp_path / "m" / "campaign.json").read_text())
    assert progress == {"accepted": 0, "campaign": spec.id,
                        "spec_sha256": campaign_module.spec_sha256(spec)}  # fmt: skip
    shutil.copy(tmp_path / "n" / "progress.json", tmp_path / "m" / "progress.json")
    before = files_digest(tmp_path / "m")
    _refused(r"m/progress\.json: the state of campaign", "campaign", "next", tmp_path / "m")
    assert files_digest(tmp_path / "m") == before
    (tmp_path / "m" / "progress.json").write_text('{"accepted": 0}')
    _refused(r"m/progress\.json: carries no campaign id", "campaign", "status", tmp_path / "m")
    spec_file = tmp_path / "n" / "campaign.json"
    spec_file.write_text(spec_file.read_text().replace('"rms": 1.0', '"rms": 2.0'))
    before = files_digest(tmp_path / "n")
    _refused(r"n/campaign\.json: changed since init", "campaign", "next", tmp_path / "n")
    assert files_digest(tmp_path / "n") == before


def _init4(d, controller, model):
    return ("campaign", "init", d, "--procedure", 4, "--inputs", 1, "--outputs", 1, "--samples",
            32, "--dt", DT, "--controller", controller, "--model", model)  # fmt: skip


def test_a_failed_init_leaves_nothing_and_the_retry_works(tmp_path, monkeypatch):
    P_hat = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=DT)
    jh.save_system(tmp_path / "model.npz", P_hat)
    jh.save_system(tmp_path / "controller.npz", jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]], dt=DT))
    (tmp_path / "bad.npz").write_bytes(b"not a system")
    jh.save_system(tmp_path / "slow.npz", jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]], dt=2 * DT))
    new, empty = tmp_path / "new" / "c", tmp_path / "empty"
    empty.mkdir()
    for d in (new, empty):
        _refused(r"bad\.npz: cannot read it", *_init4(d, tmp_path / "bad.npz", tmp_path / "model.npz"))
        _refused(r"--controller: sample time", *_init4(d, tmp_path / "slow.npz", tmp_path / "model.npz"))
    assert not (tmp_path / "new").exists() and list(empty.iterdir()) == []
    # a failure while the directory is being made (a full disk): what was made is removed
    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(campaign_module, "save_system", lambda path, sys: (
        Path(path).write_bytes(b"half"), full_disk()))  # fmt: skip
    spec = jh.CampaignSpec.power(jh.Campaign.new_id(), 4, 1, 1, 32, DT)
    for d in (new, empty):
        with pytest.raises(OSError, match="No space left"):
            jh.Campaign.create(d, spec, tmp_path / "controller.npz", tmp_path / "model.npz")
    assert not (tmp_path / "new").exists() and list(empty.iterdir()) == []
    monkeypatch.undo()
    for d in (new, empty):  # the retry is not refused as "not empty"
        assert "Procedure 4" in ok(*_init4(d, tmp_path / "controller.npz", tmp_path / "model.npz"))
        assert "experiment 1" in ok("campaign", "next", d)
    # a directory that is not empty is still refused, and left as it was
    before = _tree(new)
    _refused("not empty", *_init4(new, tmp_path / "controller.npz", tmp_path / "model.npz"))
    assert _tree(new) == before


def test_tell_writes_nothing_when_the_new_state_cannot_be_computed(campaign, monkeypatch):
    d, _, _ = campaign

    def broken(self, est, y):  # after the record was validated
        raise jh.InputError("the state update failed")

    monkeypatch.setattr(jh.Campaign, "_iteration_output", broken)
    before = files_digest(d)
    with pytest.raises(jh.InputError, match="the state update failed"):
        jh.Campaign(d).tell(d / "records" / "rec-0002.csv")
    assert files_digest(d) == before and not (d / "accepted" / "rec-0002.npz").exists()
    monkeypatch.undo()
    assert jh.Campaign(d).tell(d / "records" / "rec-0002.csv") == 2
    rec = jh.Campaign(d).accepted_records()
    assert rec.shape == (2, 1, N) and np.all(np.isfinite(rec))


def test_messages_quote_a_long_id_short(campaign, made):
    d, _, _ = campaign
    est = jh.PowerIteration.load(made / "c" / "state.npz")
    est.save(d / "state.npz", meta=est.meta | {"campaign": "\x1b[2J" + "x" * 250})
    line = _refused(r"state\.npz: the state of campaign '\\x1b\[2J", "campaign", "next", d)
    assert "\x1b" not in line and len(line) < 200 + len(str(d)), line


def test_a_long_id_in_an_edited_description_is_quoted_short(campaign):
    d, _, _ = campaign
    spec = json.loads((d / "campaign.json").read_text())
    (d / "campaign.json").write_text(json.dumps(spec | {"id": "a" * 5000}))
    line = _refused(r"campaign\.json: campaign id must be alphanumeric, at most 64 characters",
                    "campaign", "next", d)  # fmt: skip
    assert "a" * 60 not in line and len(line) < 200 + len(str(d)), line


@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_a_lock_that_is_not_a_file_is_refused_without_waiting(campaign, kind):
    d, _, _ = campaign
    (d / ".lock").unlink()
    os.mkfifo(d / ".lock") if kind == "fifo" else (d / ".lock").mkdir()
    before = _tree(d)
    _refused(r"\.lock: not a regular file", "campaign", "next", d)
    _refused(r"\.lock: not a regular file", "campaign", "tell", d, d / "records" / "rec-0002.csv")
    assert _tree(d) == before
