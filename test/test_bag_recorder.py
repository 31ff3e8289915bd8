"""bag_recorder as a real process: what it records, read back by rosbags and by rlg_nodes.bags.

Publishers run as separate rclpy processes (test/bag_publishers.py) on the test's own ROS
domain; each test asserts on the bag written (topics, types, counts, times, QoS) and on the
recorder's exit status. Every step waits for a condition (a file, flushed messages, a line of
the recorder's log, a publisher's report) with a generous deadline; no time is assumed.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import time
from pathlib import Path

import pytest
from bag_helpers import (
    BIN,
    exit_status,
    published,
    publisher_result,
    start_publisher,
    start_recorder,
    stop,
    wait_for_counts,
    wait_for_file,
    wait_until_quiet,
)
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from rlg_nodes.bags import MAX_CHUNK_BYTES, BagError, BagWriter, bag_info, mcap_path, scan_counts

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _read_all(bag: Path) -> dict[str, list]:
    """Every message of a bag by topic as (log time ns, decoded message), via rosbags alone."""
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, t_ns, data in reader.messages():
            out[conn.topic].append((t_ns, TYPESTORE.deserialize_cdr(data, conn.msgtype)))
    return out


def test_records_1khz_streams_completely(ros_env, tmp_path):
    """At 1 kHz every message of the reliable topic is in the bag, in order (with a queue for
    the whole stream: the property is no loss short of the queue bound), and the best-effort
    topic's are there in order without duplicates, short of what the transport dropped.

    With the default queue_depth of 1000 per topic a flaky-hunt run (two CPU hogs and the
    other test worker on 2 cores) lost 9 of 2000 reliable joint_states: the recorder's
    Python side got too little CPU to take 2 kHz as it came, fell more than 1000 messages
    behind, and a history of 1000 (the reader's, or the test writer's until acknowledged)
    dropped the oldest, as KEEP_LAST does. That is the documented bound (queue_depth), not a
    loss this test is about; both histories now hold the whole stream. A CI run lost 1 of
    2000 best-effort imu/roll: best effort means DDS may drop a sample under load (nothing
    resends it), so that stream is held to 99 %, and to order and uniqueness."""
    rec = start_recorder(ros_env, tmp_path, "khz", "queue_depth:=4000")
    bag = tmp_path / "khz"
    wait_for_file(mcap_path(bag), rec)
    started_ns = time.time_ns()
    pubs = [start_publisher(ros_env, "stream", "--topic", "joint_states", "--kind",
                            "joint_states", "--qos", "reliable", "--rate-hz", "1000",
                            "--count", "2000"),
            start_publisher(ros_env, "stream", "--topic", "imu/roll", "--kind", "float64",
                            "--qos", "sensor", "--rate-hz", "1000", "--count", "2000")]
    for p in pubs:
        publisher_result(p)
    wait_for_counts(mcap_path(bag), {"/joint_states": 2000, "/imu/roll": 1980}, proc=rec)
    n_roll = wait_until_quiet(mcap_path(bag), "/imu/roll", 2000)
    want = {"/joint_states": 2000, "/imu/roll": n_roll}
    seen_ns = time.time_ns()  # every message had been received and written by now
    rc, err = stop(rec)
    assert rc == 0, err

    with Reader(bag) as reader:  # the independent reader
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {"/joint_states", "/imu/roll"}
        assert conns["/joint_states"].msgtype == "sensor_msgs/msg/JointState"
        assert conns["/imu/roll"].msgtype == "std_msgs/msg/Float64"
        for topic, conn in conns.items():
            assert conn.msgcount == want[topic]
            assert conn.digest == TYPESTORE.hash_rihs01(conn.msgtype)
        qos = {t: c.ext.offered_qos_profiles[0] for t, c in conns.items()}
        assert qos["/joint_states"].reliability.name == "RELIABLE"
        assert qos["/imu/roll"].reliability.name == "BEST_EFFORT"
    msgs = _read_all(bag)
    assert [m.position[0] for _, m in msgs["/joint_states"]] == [float(k) for k in range(2000)]
    rolls = [m.data for _, m in msgs["/imu/roll"]]
    assert len(rolls) >= 1980 and set(rolls) <= {float(k) for k in range(2000)}
    assert rolls == sorted(set(rolls))  # in order, none twice
    for topic, items in msgs.items():
        times = [t for t, _ in items]
        assert times == sorted(times), topic
        # reception times on the recorder's clock, inside the recording: after the
        # publishers started, before the test found the messages on disk
        assert started_ns <= times[0] and times[-1] <= seen_ns, topic
    for t_ns, m in msgs["/joint_states"]:
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert stamp <= t_ns  # received after it was stamped

    info = bag_info(bag)  # the project's reader agrees
    assert info.version == 9 and info.storage == "mcap"
    assert {t: n for t, (_, n) in info.topics.items()} == want


def test_latched_touchdown_and_a_topic_that_appears_later(ros_env, tmp_path):
    # Stays until stopped, so the latched message outlives any start-up time of the recorder.
    latched = start_publisher(ros_env, "stream", "--topic", "touchdown", "--kind", "bool",
                              "--qos", "latched", "--count", "1", "--no-wait",
                              "--linger-s", "600")
    rec = None
    try:
        # touchdown is published (the publisher says so) before the recorder exists
        assert published(latched)["published"] == {"touchdown": 1}
        rec = start_recorder(ros_env, tmp_path, "late", "discovery_period_s:=0.2")
        bag = tmp_path / "late"
        wait_for_file(mcap_path(bag), rec)
        began = rec.wait_for_line(r"recording \d+ topics into ")
        # It records the latched topic, taking the publisher's transient local QoS ...
        td = rec.wait_for_line(r"recording /touchdown \(std_msgs/msg/Bool, reliable, "
                               r"transient_local\)")
        # ... and only now, with the recorder running, does sim/slip get a publisher: the
        # recorder can only find it by a later graph query (the late-joiner path).
        late = start_publisher(ros_env, "stream", "--topic", "sim/slip", "--kind", "float64",
                               "--rate-hz", "100", "--count", "50")
        assert publisher_result(late)["published"] == {"sim/slip": 50}
        slip = rec.wait_for_line(r"recording /sim/slip \(std_msgs/msg/Float64, reliable, "
                                 r"volatile\)")
        assert began < td < slip, rec.output()
        counts = wait_for_counts(mcap_path(bag), {"/touchdown": 1, "/sim/slip": 50}, proc=rec)
        assert counts["/touchdown"] == 1
    finally:
        if rec is not None:
            rc, err = stop(rec)
        stop(latched)
    assert rc == 0, err
    msgs = _read_all(bag)
    assert [m.data for _, m in msgs["/touchdown"]] == [True]
    assert [m.data for _, m in msgs["/sim/slip"]] == [float(k) for k in range(50)]
    with Reader(bag) as reader:
        td = next(c for c in reader.connections if c.topic == "/touchdown")
        assert td.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"


def test_sigint_finalises_and_sigkill_is_repaired_up_to_the_last_flush(ros_env, tmp_path):
    flush_s = 0.2
    rec = start_recorder(ros_env, tmp_path, "killed", f"flush_period_s:={flush_s}")
    bag = tmp_path / "killed"
    wait_for_file(mcap_path(bag), rec)
    pub = start_publisher(ros_env, "stream", "--topic", "sim/roll", "--kind", "float64",
                          "--rate-hz", "500", "--count", "2500")
    # While it runs, complete chunks with 500 messages are on disk. The file is far smaller
    # than one chunk (chunk_size_bytes defaults to MAX_CHUNK_BYTES), so the flush timer, not
    # the chunk size, closed them.
    before = wait_for_counts(mcap_path(bag), {"/sim/roll": 500}, proc=rec)["/sim/roll"]
    assert mcap_path(bag).stat().st_size < MAX_CHUNK_BYTES
    rec.send_signal(signal.SIGKILL)
    exit_status(rec)
    stop(pub)
    flushed = scan_counts(mcap_path(bag))["/sim/roll"]  # what the kill left, complete
    assert flushed >= before

    with pytest.raises(BagError, match="repair"):
        bag_info(bag)  # no metadata.yaml: refused with the way out named
    with pytest.raises(Exception):  # noqa: B017 - rosbags refuses it too
        Reader(bag).open()

    rep = subprocess.run([str(BIN / "rlg"), "bag", "repair", str(bag)], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert rep.returncode == 0, rep.stderr
    assert (bag / f"{bag.name}.mcap.damaged").exists()
    values = [m.data for _, m in _read_all(bag)["/sim/roll"]]
    # Every message the recorder had flushed before it died, as a gapless prefix, and nothing
    # else. (How much a kill loses in time depends on the machine: bench/, not here.)
    assert len(values) == flushed
    assert values == [float(k) for k in range(len(values))]

    # The same recorder stopped by SIGINT leaves a finished bag without any repair.
    rec = start_recorder(ros_env, tmp_path, "clean", f"flush_period_s:={flush_s}")
    clean = tmp_path / "clean"
    wait_for_file(mcap_path(clean), rec)
    pub = start_publisher(ros_env, "stream", "--topic", "sim/roll", "--kind", "float64",
                          "--rate-hz", "500", "--count", "300")
    publisher_result(pub)
    wait_for_counts(mcap_path(clean), {"/sim/roll": 300}, proc=rec)
    rc, err = stop(rec)
    assert rc == 0, err
    assert (clean / "metadata.yaml").exists()
    assert bag_info(clean).topics["/sim/roll"] == ("std_msgs/msg/Float64", 300)


def _limit_file_size():
    # a 200 kB file-size limit stands in for a full disk: writes beyond it fail with EFBIG
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))


def test_full_disk_is_a_clear_error_and_leaves_a_repairable_bag(ros_env, tmp_path):
    rec = start_recorder(ros_env, tmp_path, "full", "flush_period_s:=0.1",
                         preexec_fn=_limit_file_size)
    bag = tmp_path / "full"
    wait_for_file(mcap_path(bag), rec)
    # First 300 JointStates (about 70 kB: they fit), on disk in flushed chunks ...
    first = start_publisher(ros_env, "stream", "--topic", "joint_states", "--kind",
                            "joint_states", "--rate-hz", "1000", "--count", "300")
    publisher_result(first)
    wait_for_counts(mcap_path(bag), {"/joint_states": 300}, proc=rec)
    # ... then, numbered on, three times more than the limit leaves room for.
    pub = start_publisher(ros_env, "stream", "--topic", "joint_states", "--kind",
                          "joint_states", "--rate-hz", "1000", "--count", "3000",
                          "--start", "300")
    try:
        rc = exit_status(rec)  # it stops by itself
    finally:
        stop(pub)
    err = rec.output()
    assert rc == 1
    assert "File too large" in err and "rlg bag repair" in err
    assert mcap_path(bag).stat().st_size <= 200_000
    rep = subprocess.run([str(BIN / "rlg"), "bag", "repair", str(bag), "--json"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert rep.returncode == 0, rep.stderr
    values = [m.position[0] for _, m in _read_all(bag)["/joint_states"]]
    assert len(values) >= 300  # at least what was flushed before the disk filled
    assert values == [float(k) for k in range(len(values))]


def test_unwritable_directory_and_existing_bag_are_refused(ros_env, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory\n")
    rec = start_recorder(ros_env, blocker / "sub", "bag")
    assert exit_status(rec) == 2
    err = rec.output()
    assert str(blocker / "sub") in err
    assert blocker.read_text() == "not a directory\n"

    # An existing bag is never opened for writing: bytes and times unchanged.
    existing = tmp_path / "old"
    w = BagWriter(existing)
    w.open()
    conn = w.add_topic("/sim/roll", "std_msgs/msg/Float64")
    w.write(conn, 1, TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/Float64"](data=1.0),
                                             "std_msgs/msg/Float64"))
    w.close()
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in existing.iterdir()}
    rec = start_recorder(ros_env, tmp_path, "old")
    assert exit_status(rec) == 2
    err = rec.output()
    assert "exists already" in err
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in existing.iterdir()}
    assert after == before


def test_bad_parameter_stops_start_up(ros_env, tmp_path):
    rec = start_recorder(ros_env, tmp_path, "bad", "flush_period_s:=0.0")
    assert exit_status(rec) == 2
    err = rec.output()
    assert "flush_period_s" in err
    assert not (tmp_path / "bad").exists()
