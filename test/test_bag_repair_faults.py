"""`rlg bag repair` when the filesystem refuses a write (a full disk): one line naming the
cause and where, a non-zero exit, the bag byte for byte as it was, no temporary copy left.

The faults are injected at the file boundary, not in the repair: every file opened for
writing under the test's directory counts the bytes written to it against one budget, and
past it each write fails with ENOSPC, as the kernel's would; or a rename fails. One test
runs the command as a process under a real file-size limit (the kernel's EFBIG).
"""

from __future__ import annotations

import errno
import os
import pathlib
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from rlg_nodes import cli
from rlg_nodes.bags import BagError, BagWriteError, BagWriter, mcap_path, repair

BIN = Path(sys.executable).parent
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MESSAGES = 2000


def _float64(x: float) -> bytes:
    msg = TYPESTORE.types["std_msgs/msg/Float64"](data=x)
    return bytes(TYPESTORE.serialize_cdr(msg, "std_msgs/msg/Float64"))


def damaged_bag(where: Path, name: str = "torn") -> Path:
    """A bag whose recorder died after flushing MESSAGES messages: no metadata.yaml, no
    MCAP summary, half a record at the end."""
    live = where / f"{name}-live"
    w = BagWriter(live, chunk_bytes=4096)
    w.open()
    conn = w.add_topic("/sim/roll", "std_msgs/msg/Float64")
    for k in range(MESSAGES):
        w.write(conn, 10**9 + k * 10**6, _float64(float(k)))
    w.flush()
    bag = where / name
    bag.mkdir()
    data = mcap_path(live).read_bytes()
    mcap_path(bag).write_bytes(data + b"\x06" + (5000).to_bytes(8, "little") + b"\x00" * 100)
    w.abandon()
    return bag


def snapshot(directory: Path) -> dict[str, bytes]:
    """Every file under `directory` (relative name: bytes)."""
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file()}


class _Budgeted:
    """A file opened for writing whose writes fail with ENOSPC once the shared budget of
    bytes is spent (what still fits of a binary write goes first, as a short write would);
    everything else is the real file's."""

    def __init__(self, real, budget: list[int], path: str) -> None:
        self._real, self._budget, self._path = real, budget, path

    def write(self, data) -> int:
        size = len(data.encode() if isinstance(data, str) else memoryview(data).cast("B"))
        room = max(self._budget[0], 0)
        if size > room:
            if room and not isinstance(data, str):
                self._real.write(memoryview(data).cast("B")[:room])
            self._budget[0] = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), self._path)
        self._budget[0] -= size
        return self._real.write(data)

    def __getattr__(self, name):
        return getattr(self._real, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._real.close()


@pytest.fixture
def disk(monkeypatch, tmp_path):
    """disk(n): from now on only n more bytes fit on tmp_path's "filesystem"."""
    real_open = pathlib.Path.open
    budget = [sys.maxsize]

    def limited_open(self, mode="r", *args, **kwargs):
        f = real_open(self, mode, *args, **kwargs)
        writes = any(c in mode for c in "wxa+")
        if writes and Path(os.path.abspath(self)).is_relative_to(tmp_path):
            return _Budgeted(f, budget, str(self))
        return f

    monkeypatch.setattr(pathlib.Path, "open", limited_open)

    def set_room(n: int) -> None:
        budget[0] = n
    return set_room


def _repaired_size(tmp_path: Path) -> int:
    """Bytes a successful repair of damaged_bag writes into its MCAP file."""
    bag = damaged_bag(tmp_path, "probe")
    repair(bag)
    return mcap_path(bag).stat().st_size


def _assert_untouched(bag: Path, before: dict[str, bytes], entries: set[str]) -> None:
    assert snapshot(bag) == before, "the bag's files changed"
    assert {p.name for p in bag.parent.iterdir()} == entries, "something was left behind"
    assert not (bag.parent / f".{bag.name}.repair").exists()


@pytest.mark.parametrize("when", ["first write", "mid file", "metadata.yaml"])
def test_a_full_disk_leaves_the_bag_as_it_was_and_names_the_cause(tmp_path, disk, when):
    mcap_bytes = _repaired_size(tmp_path)
    bag = damaged_bag(tmp_path)
    before, entries = snapshot(bag), {p.name for p in tmp_path.iterdir()}
    disk({"first write": 0, "mid file": mcap_bytes // 2, "metadata.yaml": mcap_bytes}[when])
    with pytest.raises(BagWriteError) as caught:
        repair(bag)
    why = str(caught.value)
    assert "No space left on device" in why and str(tmp_path / ".torn.repair") in why
    assert "\n" not in why
    _assert_untouched(bag, before, entries)
    disk(sys.maxsize)  # space again: the same bag repairs
    assert repair(bag).counts == {"/sim/roll": MESSAGES}


@pytest.mark.parametrize("failing", [1, 2, 3])
def test_a_rename_that_fails_puts_the_bag_back(tmp_path, monkeypatch, failing):
    """The swap is three renames (damaged file aside, copy in, metadata.yaml in): whichever
    fails, the bag is as it was."""
    bag = damaged_bag(tmp_path)
    before, entries = snapshot(bag), {p.name for p in tmp_path.iterdir()}
    real_replace, calls = os.replace, []

    def replace(src, dst):
        calls.append((src, dst))
        if len(calls) == failing:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(BagWriteError, match="No space left on device"):
        repair(bag)
    monkeypatch.setattr(os, "replace", real_replace)
    _assert_untouched(bag, before, entries)


def test_the_command_prints_one_line_and_exits_1(tmp_path, disk, capsys):
    bag = damaged_bag(tmp_path)
    before, entries = snapshot(bag), {p.name for p in tmp_path.iterdir()}
    disk(10_000)
    assert cli.main(["bag", "repair", str(bag)]) == 1
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1, err
    assert err.startswith(f"rlg bag repair: {bag}: cannot write the repaired copy in ")
    assert "No space left on device" in err and "MB free on the filesystem of" in err
    _assert_untouched(bag, before, entries)


def _limit_file_size() -> None:
    # the kernel refuses writes past 20 kB (EFBIG) instead of killing the process
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


def test_the_command_under_a_real_file_size_limit(tmp_path):
    bag = damaged_bag(tmp_path)
    assert mcap_path(bag).stat().st_size > 20_000  # the copy cannot fit
    before, entries = snapshot(bag), {p.name for p in tmp_path.iterdir()}
    proc = subprocess.run([str(BIN / "rlg"), "bag", "repair", str(bag)], capture_output=True,
                          text=True, timeout=120, preexec_fn=_limit_file_size)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.splitlines()) == 1 and "File too large" in proc.stderr
    _assert_untouched(bag, before, entries)
    proc = subprocess.run([str(BIN / "rlg"), "bag", "repair", str(bag)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    with Reader(bag) as reader:
        assert reader.message_count == MESSAGES


def test_a_bag_that_needs_no_repair_is_still_refused_as_before(tmp_path):
    bag = damaged_bag(tmp_path)
    repair(bag)
    with pytest.raises(BagError, match="nothing to repair"):
        repair(bag)
