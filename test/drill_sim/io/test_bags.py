"""Bags of the rig (drill_sim.io.bags): split recordings, read back by two independent
readers with the same values, truncated and unclosed bags recovered and reported."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from drill_sim.io.bags import (
    BagError,
    BagRecoveryWarning,
    BagWriter,
    RigRecord,
    open_bag,
    read_record,
    write_record,
)

BAGS = Path(__file__).resolve().parents[3] / "bags"
SAMPLE_BAGS = sorted(p for p in BAGS.iterdir() if (p / "metadata.yaml").is_file()) \
    if BAGS.is_dir() else []


def make_record(n=3000, dt=1e-3, lateral=True):
    t = np.arange(n) * dt
    u = np.where(t < 0.5 * t[-1], 2.0, 3.0)
    omega_l = 5.0 + np.sin(2 * np.pi * t)
    rec = RigRecord(t=t, u=u, theta_u=4.0 * t, theta_l=np.cumsum(omega_l) * dt,
                    omega_u=np.full(n, 4.0), omega_l=omega_l)
    if lateral:
        rec.x0, rec.y0 = 1e-3 * np.cos(4 * t), 1e-3 * np.sin(4 * t)
        rec.r = np.hypot(rec.x0, rec.y0)
        rec.brake_force = 0.5 + 0.1 * np.sin(t)
    return rec


@pytest.fixture(scope="module")
def split_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run"
    rec = make_record()
    counts = write_record(path, rec, split_duration=1.0, clock_period=0.01)
    return path, rec, counts


def test_a_record_comes_back_with_the_same_values_from_a_split_bag(split_bag):
    path, rec, counts = split_bag
    assert sorted(p.name for p in path.glob("*.mcap")) == ["run_0.mcap", "run_1.mcap",
                                                           "run_2.mcap"]
    back = read_record(path)
    assert back.notes == ()
    np.testing.assert_allclose(back.t, rec.t, rtol=0, atol=1e-9)   # ns stamps
    for name in ("u", "theta_u", "theta_l", "x0", "y0", "brake_force", "omega_u", "omega_l",
                 "r"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name), err_msg=name)
    assert counts["/joint_states"] == 3000 and counts["/applied_voltage"] == 2


def test_the_split_folder_is_one_bag_for_anyreader_with_all_messages(split_bag):
    path, _, counts = split_bag
    with AnyReader([path]) as reader:
        assert reader.message_count == sum(counts.values())
        got = {c.topic: c.msgcount for c in reader.connections}
    assert got == counts


def _mcap_split_files(path: Path):
    return sorted(path.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))


def _compare_readers(path: Path, decoded_per_topic: int = 300):
    """Both readers see the same messages (topic, log time, CDR bytes) in every split,
    and their two independent decoders (rosbags, mcap-ros2-support) give the same values
    (on up to ``decoded_per_topic`` messages per topic, evenly spread)."""
    raw_a: dict = {}
    types: dict = {}
    with AnyReader([path]) as reader:
        for c, t, data in reader.messages():
            raw_a.setdefault(c.topic, []).append((t, bytes(data)))
            types[c.topic] = c.msgtype
        for msgs in raw_a.values():
            msgs.sort()
        pick = {topic: max(1, len(msgs) // decoded_per_topic) for topic, msgs in raw_a.items()}
        dec_a = {topic: [(t, reader.deserialize(d, types[topic]))
                         for t, d in msgs[::pick[topic]]] for topic, msgs in raw_a.items()}
    raw_b: dict = {}
    decoders: dict = {}
    factory = DecoderFactory()
    for file in _mcap_split_files(path):
        with file.open("rb") as fh:
            for schema, channel, m in make_reader(fh).iter_messages(log_time_order=True):
                raw_b.setdefault(channel.topic, []).append((m.log_time, bytes(m.data)))
                if channel.topic not in decoders:
                    decoders[channel.topic] = factory.decoder_for(channel.message_encoding,
                                                                  schema)
    for msgs in raw_b.values():
        msgs.sort()
    assert sorted(raw_a) == sorted(raw_b)
    for topic in raw_a:
        assert raw_a[topic] == raw_b[topic], topic
    assert "/joint_states" in raw_a
    for topic, msgtype in types.items():
        a = dec_a[topic]
        b = [(t, decoders[topic](d)) for t, d in raw_b[topic][::pick[topic]]]
        assert len(a) == len(b) > 0, topic
        assert [t for t, _ in a] == [t for t, _ in b], topic
        for (_, x), (_, y) in zip(a, b, strict=True):
            if msgtype == "sensor_msgs/msg/JointState":
                assert list(x.name) == list(y.name)
                assert (x.header.stamp.sec, x.header.stamp.nanosec) == \
                    (y.header.stamp.sec, y.header.stamp.nanosec)
                np.testing.assert_array_equal(x.position, np.asarray(y.position))
                np.testing.assert_array_equal(x.velocity, np.asarray(y.velocity))
            elif msgtype == "std_msgs/msg/Float64":
                assert x.data == y.data
            elif msgtype == "geometry_msgs/msg/Vector3Stamped":
                assert (x.vector.x, x.vector.y) == (y.vector.x, y.vector.y)
            elif msgtype == "geometry_msgs/msg/WrenchStamped":
                assert (x.wrench.force.x, x.wrench.torque.z) == \
                    (y.wrench.force.x, y.wrench.torque.z)
            elif msgtype == "rosgraph_msgs/msg/Clock":
                assert (x.clock.sec, x.clock.nanosec) == (y.clock.sec, y.clock.nanosec)
            elif msgtype == "std_msgs/msg/String":
                assert x.data == y.data


def test_rosbags_and_the_independent_mcap_reader_give_the_same_values(split_bag):
    _compare_readers(split_bag[0])


@pytest.mark.parametrize("bag", SAMPLE_BAGS, ids=lambda p: p.name)
def test_sample_bags_read_the_same_with_rosbags_and_mcap_and_are_small(bag):
    size = sum(f.stat().st_size for f in bag.iterdir())
    assert size < 5e6, f"{bag.name} is {size / 1e6:.1f} MB"
    _compare_readers(bag)
    rec = read_record(bag)
    assert rec.t.size > 1000 and rec.notes == ()


@pytest.mark.parametrize("keep, expected", [(-200, 3000), (0.5, 2000)],
                         ids=["index-cut-off", "cut-mid-chunk"])
def test_a_truncated_split_is_recovered_up_to_the_cut_and_said_so(split_bag, tmp_path, keep,
                                                                   expected):
    """Cutting the end (index, footer) off the last split loses no message; cutting into
    its data loses the chunk that was cut (rosbags writes chunks of up to 1 MiB), and
    the closed splits before it stay whole."""
    path, rec, _ = split_bag
    bad = tmp_path / "run"
    bad.mkdir()
    for f in path.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    last = bad / "run_2.mcap"
    data = last.read_bytes()
    if keep > 0:        # into the middle of the last chunk (the summary may be larger)
        with open(path / "run_2.mcap", "rb") as fh:
            chunk = make_reader(fh).get_summary().chunk_indexes[-1]
        keep = chunk.chunk_start_offset + int(chunk.chunk_length * keep)
    last.write_bytes(data[:keep])
    with pytest.warns(BagRecoveryWarning, match="run_2.mcap truncated"):
        back = read_record(bad)
    n_js = expected
    note = next(n for n in back.notes if "run_2.mcap truncated" in n)
    listed = 5100   # joint_states, lateral, brake, filtered x2 for 1000 samples + clock
    assert f"of {listed} listed" in note
    assert back.t.size == n_js
    np.testing.assert_array_equal(back.theta_l, rec.theta_l[:n_js])
    np.testing.assert_array_equal(back.u, rec.u[:n_js])


KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from drill_sim.io.bags import BagWriter, joint_state
    w = BagWriter(sys.argv[1], split_duration=1.0)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    for k in range(int(sys.argv[2])):
        t = k * 1e-3
        w.write_msg("/joint_states", int(k * 1e6), joint_state(w.store, t, ["upper_disc",
                    "lower_disc"], [t, 2 * t]))
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_a_killed_writer_loses_at_most_its_last_split(tmp_path):
    path = tmp_path / "killed"
    env = {k: v for k, v in os.environ.items()}
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path), "2500"], env=env,
                          timeout=60)
    assert proc.returncode == -9
    assert (path / "metadata.yaml").is_file() and (path / "killed_2").is_dir()
    with pytest.warns(BagRecoveryWarning, match="unfinished split killed_2"):
        bag = open_bag(path)
    # the two closed splits are complete; the unfinished one had nothing on disk yet
    assert 2000 <= bag.counts["/joint_states"] <= 2500
    with AnyReader([path]) as reader:            # the closed part is a valid bag as it is
        assert reader.message_count == 2000


def test_bad_bag_paths_give_errors_that_name_them(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        open_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        open_bag(tmp_path / "empty")
    (tmp_path / "file.mcap").write_bytes(b"not an mcap")
    with pytest.raises(BagError, match="is a file"):
        open_bag(tmp_path / "file.mcap")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"\x00" * 100)
    with pytest.raises(BagError, match="no readable messages.*junk_0.mcap"):
        open_bag(junk)


def test_missing_topics_are_named(tmp_path):
    path = tmp_path / "novolt"
    with BagWriter(path) as bag:
        bag.add_topic("/rig2/joint_states", "sensor_msgs/msg/JointState")
    with pytest.raises(BagError, match=r"/joint_states.*/applied_voltage or /motor_voltage"):
        read_record(path)
    with pytest.raises(BagError, match=r"missing topic\(s\) /rig2/applied_voltage or"):
        read_record(path, namespace="rig2")


def test_a_rig_topic_is_added_with_the_tables_type_unless_one_is_given(tmp_path):
    with BagWriter(tmp_path / "typed") as bag:
        bag.add_topic("/rig2/lateral_displacement")
        bag.add_topic("/clock")
        bag.add_topic("/rig2/custom", "std_msgs/msg/String")
        with pytest.raises(BagError, match="'/rig2/custom2' is not in the topic table"):
            bag.add_topic("/rig2/custom2")
        with pytest.raises(BagError, match="already added with type"):
            bag.add_topic("/clock", "std_msgs/msg/Float64")
    assert bag.topics == {"/rig2/lateral_displacement": "geometry_msgs/msg/Vector3Stamped",
                          "/clock": "rosgraph_msgs/msg/Clock",
                          "/rig2/custom": "std_msgs/msg/String"}


def test_a_rig_topic_of_another_type_than_the_tables_is_named(tmp_path):
    path = tmp_path / "badtype"
    with BagWriter(path) as bag:
        bag.add_topic("/rig2/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/rig2/applied_voltage", "std_msgs/msg/Float64")
        bag.add_topic("/rig2/brake_force", "std_msgs/msg/Float64")
        bag.add_topic("/brake_force", "std_msgs/msg/Float64")   # not in the rig's namespace
    with pytest.raises(BagError, match=r"topic '/rig2/brake_force' has type "
                       r"'std_msgs/msg/Float64', expected 'geometry_msgs/msg/WrenchStamped'"):
        read_record(path, namespace="rig2")


def test_a_namespaced_record_reads_back_and_the_events_come_in_order(tmp_path):
    import json

    from drill_sim.io.bags import read_events

    path = tmp_path / "ns"
    rec = make_record(n=500, lateral=False)
    counts = write_record(path, rec, namespace="rig4")
    assert sorted(counts) == ["/rig4/applied_voltage", "/rig4/joint_states",
                              "/rig4/joint_states_filtered"]
    back = read_record(path, namespace="rig4")
    np.testing.assert_array_equal(back.omega_l, rec.omega_l)
    assert back.x0 is None and back.r is None and back.brake_force is None
    events = tmp_path / "events"
    with BagWriter(events) as bag:
        bag.add_topic("/rig4/experiment_event", "std_msgs/msg/String")
        string = bag.store.types["std_msgs/msg/String"]
        for k, ev in enumerate(("step_start", "step_end", "done")):
            bag.write_msg("/rig4/experiment_event", k * 10**9,
                          string(data=json.dumps({"event": ev, "step": k})))
    assert [e["event"] for e in read_events(events, namespace="rig4")] == [
        "step_start", "step_end", "done"]
    assert read_events(events) == []


def test_an_existing_or_unwritable_bag_folder_is_refused_and_left_alone(tmp_path):
    existing = tmp_path / "old"
    existing.mkdir()
    (existing / "keep.txt").write_text("data")
    with pytest.raises(BagError, match="exists already"):
        BagWriter(existing)
    assert (existing / "keep.txt").read_text() == "data"
    with pytest.raises(BagError, match="parent folder .* does not exist"):
        BagWriter(tmp_path / "no" / "such" / "bag")
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(BagError, match="'.*a_file' is not a folder"):
        BagWriter(blocker / "bag")
    with pytest.raises(BagError, match="kernel pseudo file system"):
        BagWriter("/proc/drill_bag")
    with pytest.raises(BagError, match="split_duration"):
        BagWriter(tmp_path / "x", split_duration=0.0)


def test_the_voltage_is_placed_at_the_tick_it_was_published_with(tmp_path):
    """A recorder on wall time: the header stamps are simulation time, the log times are
    not; the voltage (no header) goes to the stamp of the joint_states received before
    it -- and via the log time where joint_states has a gap."""
    path = tmp_path / "wall"
    offset_ns = 1_700_000_000 * 10**9
    with BagWriter(path) as bag:
        from drill_sim.io.bags import float64, joint_state

        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/applied_voltage", "std_msgs/msg/Float64")
        for k in range(100):
            t = k * 1e-2
            bag.write_msg("/joint_states", offset_ns + k * 10**7,
                          joint_state(bag.store, t, ["upper_disc", "lower_disc"], [t, t]))
            if k in (0, 50):      # after joint_states of the same tick, as the plant does
                bag.write_msg("/applied_voltage", offset_ns + k * 10**7 + 3 * 10**5,
                              float64(bag.store, 1.0 if k == 0 else 4.0))
    rec = read_record(path)
    assert rec.x0 is None and rec.omega_l is None and rec.r is None
    np.testing.assert_array_equal(rec.u, np.where(np.arange(100) < 50, 1.0, 4.0))

    gap = tmp_path / "gap"         # joint_states lost from 0.3 s to 0.7 s; 4 V at 0.5 s
    with BagWriter(gap) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/applied_voltage", "std_msgs/msg/Float64")
        for k in range(100):
            t = k * 1e-2
            if not 30 <= k < 70:
                bag.write_msg("/joint_states", offset_ns + k * 10**7,
                              joint_state(bag.store, t, ["upper_disc", "lower_disc"], [t, t]))
            if k in (0, 50):
                bag.write_msg("/applied_voltage", offset_ns + k * 10**7,
                              float64(bag.store, 1.0 if k == 0 else 4.0))
    rec = read_record(gap)
    np.testing.assert_array_equal(rec.u, np.where(rec.t < 0.5, 1.0, 4.0))


@pytest.mark.parametrize("bag", SAMPLE_BAGS, ids=lambda p: p.name)
def test_the_numpy_fast_path_reads_what_rosbags_decodes_message_by_message(bag):
    from drill_sim.io import bags as bag_io

    b = open_bag(bag)
    for topic, msgtype in b.topics.items():
        if msgtype != "sensor_msgs/msg/JointState" or not b.counts[topic]:
            continue
        datas = [m[3] for m in b.messages([topic])]
        first = b.decode(datas[0], msgtype)
        fields = ["stamp", *[(seq, k) for seq in ("position", "velocity")
                             for k in range(len(getattr(first, seq)))]]
        fast = bag_io._columns(b.store, msgtype, datas, fields, topic)
        slow = [[bag_io._field_value(b.decode(d, msgtype), f) for f in fields]
                for d in datas[:: max(1, len(datas) // 500)]]
        np.testing.assert_array_equal(fast[:: max(1, len(datas) // 500)], slow)


def test_a_corrupt_message_is_a_bag_error_naming_the_topic(split_bag):
    from drill_sim.io import bags as bag_io

    b = open_bag(split_bag[0])
    datas = [m[3] for m in b.messages(["/joint_states"])][:10]
    datas[5] = datas[5][:-9]
    with pytest.raises(BagError, match="'/joint_states': message 5 is not a valid"):
        bag_io._columns(b.store, "sensor_msgs/msg/JointState", datas, ["stamp"],
                        "/joint_states")


def test_batches_out_of_log_time_order_over_many_chunks_keep_every_index_right(tmp_path):
    """BagWriter.write_batch lays out the MCAP records itself: the chunk, message-index,
    chunk-index and statistics records must be what readers seek with. Several 1 MiB
    chunks, log times out of order across topics (a recorder on simulated time writes the
    filter's outputs at their own, older stamps), a topic added in the middle of a split:
    rosbags and the mcap library's indexed reader give every message, in log-time order,
    and the summary counts them per channel."""
    from mcap.reader import make_reader as mcap_reader

    from drill_rig import interface
    from drill_rig.transport import cdr

    n = 12000
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000
    sec, nanosec = cdr.stamps(t_ns * 1e-9)
    js = cdr.joint_state_template(interface.JOINTS, 2, 2).encode(
        sec=sec, nanosec=nanosec, position=np.column_stack((t_ns, -t_ns)) * 1e-9,
        velocity=np.ones((n, 2)))
    volt = cdr.float64_template().encode(data=np.arange(n) * 0.5)
    path = tmp_path / "b"
    written = []
    with BagWriter(path, split_duration=7.0) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/joint_states_filtered", "sensor_msgs/msg/JointState")
        for start in range(0, n, 250):
            if start == 3000:                        # mid-chunk of the first split
                bag.add_topic("/applied_voltage", "std_msgs/msg/Float64")
            batch = []
            for k in range(start, start + 250):
                batch.append(("/joint_states", t_ns[k], js[k]))
                if k >= 20:                          # the filtered stream lags 20 ticks
                    batch.append(("/joint_states_filtered", t_ns[k - 20], js[k - 20]))
                if start >= 3000:
                    batch.append(("/applied_voltage", t_ns[k], volt[k]))
            bag.write_batch(batch)
            written += batch
    splits = sorted(path.glob("b_*.mcap"))
    assert len(splits) == 2
    want = sorted((topic, int(t), bytes(d)) for topic, t, d in written)
    for split in splits:                      # each split in log-time order
        with AnyReader([split]) as reader:
            times = [t for _, t, _ in reader.messages()]
        assert times == sorted(times)
    with AnyReader([path]) as reader:
        got = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    assert sorted(got) == want
    from_mcap = []
    for split in splits:
        with split.open("rb") as fh:
            reader = mcap_reader(fh)
            summary = reader.get_summary()
            assert len(summary.chunk_indexes) >= 2
            stats = summary.statistics
            topics = {c.id: c.topic for c in summary.channels.values()}
            msgs = list(reader.iter_messages(log_time_order=True))
            times = [m.log_time for _, _, m in msgs]
            assert times == sorted(times)
            assert stats.message_count == len(msgs)
            assert stats.message_start_time == times[0]
            assert stats.message_end_time == times[-1]
            for cid, count in stats.channel_message_counts.items():
                assert count == sum(1 for _, c, _ in msgs if c.id == cid), topics[cid]
            from_mcap += [(c.topic, m.log_time, bytes(m.data)) for _, c, m in msgs]
    assert sorted(from_mcap) == want
    assert open_bag(path).counts == {"/joint_states": n, "/joint_states_filtered": n - 20,
                                     "/applied_voltage": n - 3000}


def test_u_is_the_effort_of_each_tick_where_joint_states_carries_it_else_the_voltages(tmp_path):
    """The plant's joint_states carry the voltage applied at each tick as the effort of
    upper_disc: read_record takes u from there; a bag of an older plant (no effort) still
    reads u from applied_voltage."""
    from drill_sim.io.bags import float64, joint_state

    t = np.arange(1, 6) * 1e-3
    for name, effort in (("new", (1.0, 1.0, 2.5, 2.5, 3.0)), ("old", None)):
        with BagWriter(tmp_path / name) as bag:
            bag.add_topic("/joint_states")
            bag.add_topic("/applied_voltage")
            for k, tk in enumerate(t):
                ns = int(round(tk * 1e9))
                bag.write_msg("/joint_states", ns, joint_state(
                    bag.store, tk, ["upper_disc", "lower_disc"], [tk, 2 * tk],
                    effort=() if effort is None else (effort[k], 0.0)))
                if k == 0:
                    bag.write_msg("/applied_voltage", ns, float64(bag.store, 1.0))
        rec = read_record(tmp_path / name)
        expected = [1.0] * 5 if effort is None else list(effort)
        assert rec.u.tolist() == expected
def test_stamped_topics_carry_the_tables_frames_and_lateral_filtered_is_a_vector(split_bag):
    from drill_sim.io import topics

    path, rec, _ = split_bag
    bag = open_bag(path)
    assert bag.topics["/lateral_filtered"] == "geometry_msgs/msg/Vector3Stamped"
    frames = {}
    for topic, _, msg in bag.decoded():
        if hasattr(msg, "header"):
            frames.setdefault(topic, set()).add(msg.header.frame_id)
    assert frames == {"/joint_states": {"rig_base"}, "/joint_states_filtered": {"rig_base"},
                      "/lateral_displacement": {"rig_base"}, "/brake_force": {"brake"},
                      "/lateral_filtered": {"rig_base"}}
    assert set().union(*frames.values()) <= set(topics.FRAMES)
    first = next(m for t, _, m in bag.decoded(["/lateral_filtered"]))
    assert (first.vector.x, first.vector.y, first.vector.z) == (rec.x0[0], rec.y0[0],
                                                               rec.r[0])


def test_an_old_bag_with_lateral_filtered_as_a_joint_state_still_reads(tmp_path):
    """Bags recorded before lateral_filtered was a Vector3Stamped hold it as a JointState
    with names x0, y0, r (the topic table's legacy layout): r reads from it the same."""
    from drill_sim.io import topics
    from drill_sim.io.bags import float64, joint_state

    path = tmp_path / "old"
    n = 200
    t = np.arange(n) * 1e-3
    r = 1e-3 * (1 + t)
    with BagWriter(path) as bag:
        bag.add_topic("/joint_states")
        bag.add_topic("/applied_voltage")
        bag.add_topic("/lateral_filtered", "sensor_msgs/msg/JointState")
        for k in range(n):
            ns = int(round(t[k] * 1e9))
            bag.write_msg("/joint_states", ns, joint_state(bag.store, t[k], topics.JOINTS,
                                                           (t[k], t[k])))
            if k == 0:
                bag.write_msg("/applied_voltage", ns, float64(bag.store, 2.0))
            bag.write_msg("/lateral_filtered", ns, joint_state(
                bag.store, t[k], topics.LATERAL_FILTERED_NAMES, (r[k], 0.0, r[k])))
    back = read_record(path)
    np.testing.assert_array_equal(back.r, r)
    np.testing.assert_array_equal(back.u, np.full(n, 2.0))


def test_the_bag_has_rosbag2s_fields(split_bag):
    """metadata.yaml and the MCAP files field by field as rosbag2 (Kilted, metadata
    version 9, its MCAP storage plugin) writes them: the metadata keys, per topic the
    offered QoS as a list with rmw's policy names and the type hash, per file the counts
    and times; MCAP profile ros2, schemas ros2msg with the dependencies, messages cdr,
    channel metadata offered_qos_profiles and topic_type_hash, a rosbag2 metadata record."""
    import yaml

    path, _, counts = split_bag
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert set(info) == {"version", "storage_identifier", "duration", "starting_time",
                         "message_count", "topics_with_message_count", "compression_format",
                         "compression_mode", "relative_file_paths", "files", "custom_data",
                         "ros_distro"}
    assert (info["version"], info["storage_identifier"], info["ros_distro"]) == (
        9, "mcap", "kilted")
    assert info["compression_format"] == info["compression_mode"] == ""   # chunk zstd
    assert info["relative_file_paths"] == [f["path"] for f in info["files"]] == [
        "run_0.mcap", "run_1.mcap", "run_2.mcap"]
    assert info["message_count"] == sum(f["message_count"] for f in info["files"]) == sum(
        counts.values())
    assert set(info["duration"]) == {"nanoseconds"}
    assert set(info["starting_time"]) == {"nanoseconds_since_epoch"}
    by_topic = {e["topic_metadata"]["name"]: e for e in info["topics_with_message_count"]}
    assert {t: e["message_count"] for t, e in by_topic.items()} == counts
    js = by_topic["/joint_states"]["topic_metadata"]
    assert js["type"] == "sensor_msgs/msg/JointState" and js["serialization_format"] == "cdr"
    assert js["type_description_hash"].startswith("RIHS01_")
    (qos,) = js["offered_qos_profiles"]
    assert qos == {"history": "keep_last", "depth": 1000, "reliability": "reliable",
                   "durability": "volatile", "deadline": {"sec": 9223372036,
                                                          "nsec": 854775807},
                   "lifespan": {"sec": 9223372036, "nsec": 854775807},
                   "liveliness": "automatic",
                   "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                   "avoid_ros_namespace_conventions": False}
    with open(path / "run_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        records = [m.name for m in reader.iter_metadata()]
    assert records == ["rosbag2"]
    schemas = {s.name: s for s in summary.schemas.values()}
    assert {s.encoding for s in schemas.values()} == {"ros2msg"}
    assert b"MSG: std_msgs/Header" in schemas["sensor_msgs/msg/JointState"].data
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        expected = by_topic[channel.topic]["topic_metadata"]["type_description_hash"]
        assert channel.metadata["topic_type_hash"] == expected
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == by_topic[
            channel.topic]["topic_metadata"]["offered_qos_profiles"]
