"""The record of what ftcontrol wrote into a folder (:mod:`ftcontrol.writers.manifest`): what
``--overwrite`` may delete. The commands' own checks are in tests/test_run_cli.py,
tests/test_compare.py and tests/test_campaign.py; the corpus (tests/test_corpus.py) plants a
user's files in every output folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ftcontrol import ConfigError
from ftcontrol.writers import manifest


def _folder(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    (out / "figures").mkdir(parents=True)
    for name, text in {"a.json": "{}", "figures/f.png": "png", "log.jsonl": "1\n"}.items():
        (out / name).write_text(text)
    manifest.record(out, [out / "a.json", "figures/f.png"])
    manifest.record(out, ["log.jsonl"], hashed=False)
    return out


def test_the_record_lists_what_was_recorded_with_its_hash(tmp_path: Path) -> None:
    out = _folder(tmp_path)
    data = json.loads((out / manifest.MANIFEST).read_text())
    assert set(data["files"]) == {"a.json", "figures/f.png", "log.jsonl"}
    assert data["files"]["log.jsonl"] is None
    # the SHA-256 of "{}" (independent: hashlib's documented value for these bytes)
    assert data["files"]["a.json"] == (
        "44136fa355b3678a1146ad16f7e8649e94fb4fc21fe77e8310c060f61caaff8a"
    )
    assert not (out / (manifest.MANIFEST + ".part")).exists()


def test_clear_removes_only_unchanged_recorded_files(tmp_path: Path) -> None:
    out = _folder(tmp_path)
    (out / "mine.txt").write_text("the user's")
    (out / "log.jsonl").write_text("1\n2\n")  # not hashed: grows, still ours
    removed = manifest.clear(out, ["a.json"], ["figures/f.png", "log.jsonl", "mine.txt"])
    assert removed == ["a.json", "figures/f.png", "log.jsonl"]
    assert (out / "mine.txt").read_text() == "the user's"  # named, but not recorded: kept
    assert manifest.read(out) == {}


def test_clear_refuses_a_users_file_it_would_write_over_and_removes_nothing(
    tmp_path: Path,
) -> None:
    out = _folder(tmp_path)
    (out / "b.md").write_text("the user's")
    with pytest.raises(ConfigError, match=r"b\.md.* is not ftcontrol's"):
        manifest.clear(out, ["a.json", "b.md"])
    assert (out / "a.json").is_file() and (out / "b.md").read_text() == "the user's"
    # a recorded file changed since is the user's now
    (out / "a.json").write_text('{"edited": true}')
    with pytest.raises(ConfigError, match=r"a\.json.*changed since"):
        manifest.clear(out, ["a.json"])
    assert (out / "a.json").read_text() == '{"edited": true}'
    # ... and kept, unmentioned, when the command does not write it
    assert manifest.clear(out, ["figures/f.png"]) == ["figures/f.png"]
    assert (out / "a.json").is_file()


def test_a_half_written_file_is_ours_only_when_recorded(tmp_path: Path) -> None:
    """write_atomically records the .part before writing it: a kill leaves it ours. A .part
    the record does not list is a user's file like any other."""
    out = _folder(tmp_path)
    (out / "c.npz.part").write_bytes(b"half")
    with pytest.raises(ConfigError, match=r"c\.npz\.part.* is not ftcontrol's"):
        manifest.clear(out, ["c.npz"])  # it writes c.npz through c.npz.part
    assert manifest.clear(out, ["d.npz"], ["c.npz"]) == []  # not written over: kept
    assert (out / "c.npz.part").read_bytes() == b"half"
    manifest.record(out, ["c.npz.part"], hashed=False)  # as write_atomically does first
    assert manifest.clear(out, ["c.npz"]) == ["c.npz.part"]


def test_a_broken_record_lists_nothing(tmp_path: Path) -> None:
    out = _folder(tmp_path)
    (out / manifest.MANIFEST).write_text("{not json")
    assert manifest.read(out) == {}
    with pytest.raises(ConfigError, match=r"a\.json"):  # nothing counts as ftcontrol's then
        manifest.clear(out, ["a.json"])
    (out / manifest.MANIFEST).write_text('{"files": ["a.json"]}')
    assert manifest.read(out) == {}
