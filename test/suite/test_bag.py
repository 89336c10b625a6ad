"""Bag writing, reading and recovery without ROS: rosbags serializes the messages."""
import base64
import io
import signal
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rosbags.interfaces import QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from arm_bag import (SUITE_TOPICS, BagError, BagWriter, join_tracking, read_bag,
                            recover_bag)
from arm_ros import contract

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STRING = TYPESTORE.types["std_msgs/msg/String"]
TOPIC = contract.ROBOT_DESCRIPTION.name


def _string(k):
    # long payloads: a chunk is then far larger than its message index records
    return TYPESTORE.serialize_cdr(STRING(data=f"{k:04d}" + "x" * 300), "std_msgs/msg/String")


def _payloads(bag_path):
    with Reader(bag_path) as reader:
        return [bytes(d) for _, _, d in reader.messages()]


def test_unclosed_bag_is_refused_then_rebuilt_from_its_flushed_chunks(tmp_path):
    """Cut the file of an unclosed bag anywhere: recovery keeps exactly the complete chunks."""
    source = tmp_path / "source"
    writer = BagWriter(source, {TOPIC: SUITE_TOPICS[TOPIC]})
    mcap = source / "source.mcap"
    sizes = []
    for chunk in range(4):
        for k in range(5):
            writer.write(TOPIC, 1000 * (5 * chunk + k), _string(5 * chunk + k))
        writer.flush()
        sizes.append(mcap.stat().st_size)
    data = mcap.read_bytes()
    expected = [_string(k) for k in range(20)]
    cuts = {}
    for k, size in enumerate(sizes):
        cuts[size] = 5 * (k + 1)                     # right after chunk k and its index
        start = sizes[k - 1] if k else 0
        cuts[(start + size) // 2] = 5 * k            # in the middle of chunk k: torn
    for cut, count in sorted(cuts.items()):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / f"cut{cut}.mcap").write_bytes(data[:cut])
        with pytest.raises(BagError, match="recover"):
            read_bag(bag)
        result = recover_bag(bag)
        # a torn first chunk takes the channel definitions with it: an empty bag
        counts = {TOPIC: count} if count else {}
        assert result.recovered and result.counts == counts, cut
        if cut in sizes:
            assert result.discarded_bytes == 0 and result.stop == "end of file"
        else:
            assert result.stop == "torn record"
            if count:
                assert result.discarded_bytes == cut - sizes[count // 5 - 1]
        assert _payloads(bag) == expected[:count]
        assert (bag / f"cut{cut}.mcap.truncated").read_bytes() == data[:cut]
        assert read_bag(bag).counts == counts
    # The third chunk's length made absurd: the first two chunks are kept, and the scan says why
    bag = tmp_path / "corrupt"
    bag.mkdir()
    broken = bytearray(data[:sizes[3]])
    broken[sizes[1] + 8] ^= 0xFF  # most significant byte of the record length: absurd size
    (bag / "corrupt.mcap").write_bytes(bytes(broken))
    result = recover_bag(bag)
    assert result.counts == {TOPIC: 10} and result.stop == "torn record"
    assert _payloads(bag) == expected[:10]
    writer.close()


def _mcap_library_file(compression: str, count: int):
    """An MCAP file as another writer makes it (the ``mcap`` library's, chunked, compressed,
    each chunk with its CRC), left open as a killed process leaves it: (its bytes, {file size
    once a chunk was written: the messages written by then})."""
    from mcap.writer import CompressionType, Writer
    rng = np.random.default_rng(7)
    stream = io.BytesIO()
    writer = Writer(stream, chunk_size=2000, compression=CompressionType[compression])
    writer.start(profile="ros2", library="test")
    schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
    channel = writer.register_channel(TOPIC, "cdr", schema)
    ends, payloads = {}, []
    for k in range(count):
        # random text: a compressed chunk stays far larger than its message index
        text = base64.b64encode(rng.bytes(240)).decode()
        payloads.append(TYPESTORE.serialize_cdr(STRING(data=text), "std_msgs/msg/String"))
        before = len(stream.getbuffer())
        writer.add_message(channel, log_time=1000 * k, data=payloads[-1], publish_time=1000 * k)
        if len(stream.getbuffer()) != before:
            ends[len(stream.getbuffer())] = k + 1
    return bytes(stream.getbuffer()), ends, payloads


@pytest.mark.parametrize("compression", ["ZSTD", "LZ4", "NONE"])
def test_chunks_of_another_writer_compressed_or_not_are_recovered_up_to_a_tear(tmp_path,
                                                                              compression):
    data, ends, payloads = _mcap_library_file(compression, 40)
    assert len(ends) >= 4, ends
    cuts, start, before = {}, 0, 0  # cut -> (messages kept, where the kept records end)
    for end, count in sorted(ends.items()):
        cuts[end] = (count, end)                        # right after a chunk and its index
        cuts[(start + end) // 2] = (before, start)      # inside the chunk: torn
        start, before = end, count
    for cut, (kept, good) in sorted(cuts.items()):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / f"cut{cut}.mcap").write_bytes(data[:cut])
        result = recover_bag(bag)
        # a torn first chunk takes the channel definitions with it: an empty bag
        assert result.counts == ({TOPIC: kept} if kept else {}), (cut, result)
        assert result.stop == ("end of file" if cut in ends else "torn record"), (cut, result)
        if kept:
            assert result.discarded_bytes == cut - good, (cut, result)
        assert _payloads(bag) == payloads[:kept]


def test_a_chunk_whose_checksum_fails_ends_the_recovery_before_it(tmp_path):
    data, ends, payloads = _mcap_library_file("NONE", 40)
    first, second, third = sorted(ends)[:3]
    broken = bytearray(data[:third])
    broken[(first + second) // 2] ^= 0x01  # a message byte of the second chunk
    bag = tmp_path / "crc"
    bag.mkdir()
    (bag / "crc.mcap").write_bytes(bytes(broken))
    result = recover_bag(bag)
    assert result.counts == {TOPIC: ends[first]}
    assert result.stop.startswith(f"malformed record at byte {first}: crc validation failed")
    assert result.discarded_bytes == third - first
    assert _payloads(bag) == payloads[:ends[first]]


def test_a_closed_file_without_its_metadata_is_rebuilt_from_its_data_section(tmp_path):
    """The summary after the data end repeats the schemas and channels: it is not read again."""
    bag = tmp_path / "bag"
    writer = BagWriter(bag, {TOPIC: SUITE_TOPICS[TOPIC]})
    for k in range(3):
        writer.write(TOPIC, k, _string(k))
    writer.close()
    (bag / "metadata.yaml").unlink()
    data = (bag / "bag.mcap").read_bytes()
    # MCAP spec: the file ends with the footer record (summary start u64, summary offset
    # start u64, summary CRC u32) and the magic; the summary starts right after the data end
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    assert 0 < summary_start < len(data)
    result = recover_bag(bag)
    assert result.recovered and result.stop == "data end" and result.counts == {TOPIC: 3}
    assert result.discarded_bytes == len(data) - summary_start
    assert _payloads(bag) == [_string(k) for k in range(3)]


def test_a_file_that_is_not_mcap_is_refused(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match=r"bag.mcap: not an MCAP file \(bad magic\)"):
        recover_bag(bag)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no rebuild left behind


def test_recover_from_the_shell(tmp_path, capsys):
    from arm_bag.recover import main
    writer = BagWriter(tmp_path / "bag", {TOPIC: SUITE_TOPICS[TOPIC]})
    writer.write(TOPIC, 1, _string(1))
    writer.flush()  # never closed
    assert main(["recover", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    assert "recovered 1 messages" in out and "bag.mcap.truncated" in out
    assert main(["info", str(tmp_path / "bag")]) == 0
    assert "/robot_description  std_msgs/msg/String  1" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "nothing")]) == 1
    assert "error: " in capsys.readouterr().err


def test_a_killed_writer_process_loses_only_what_it_had_not_flushed(tmp_path):
    bag = tmp_path / "bag"
    topic = contract.CLOCK_TOPIC.name
    script = textwrap.dedent(f"""
        import os, signal
        from rosbags.typesys import Stores, get_typestore
        from arm_bag import SUITE_TOPICS, BagWriter
        ts = get_typestore(Stores.ROS2_JAZZY)
        w = BagWriter({str(bag)!r}, {{{topic!r}: SUITE_TOPICS[{topic!r}]}})
        clock = ts.types["rosgraph_msgs/msg/Clock"]
        time = ts.types["builtin_interfaces/msg/Time"]
        for k in range(30):
            w.write({topic!r}, k, ts.serialize_cdr(clock(clock=time(sec=k, nanosec=0)),
                                                  "rosgraph_msgs/msg/Clock"))
            if k == 19:
                w.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], timeout=60)
    assert proc.returncode == -signal.SIGKILL
    recover_bag(bag, keep_original=False)
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    np.testing.assert_array_equal(read_bag(bag)[contract.CLOCK_TOPIC.name].clock, np.arange(20.0))
    # the rebuilt bag offers the topic's QoS again (for ros2 bag play): /clock is best effort
    with Reader(bag) as reader:
        (connection,) = reader.connections
    (qos,) = connection.ext.offered_qos_profiles
    assert qos.reliability == QosReliability.BEST_EFFORT and qos.depth == 1


def test_read_errors_name_the_bag_and_topic(tmp_path):
    with pytest.raises(BagError, match="no such bag directory"):
        read_bag(tmp_path / "missing")
    writer = BagWriter(tmp_path / "bag", {TOPIC: SUITE_TOPICS[TOPIC]})
    writer.write(TOPIC, 5, _string(0))
    writer.close()
    with pytest.raises(BagError, match=r"bag: no topic /joint_states in the bag \(topics: "
                                       r"/robot_description\)"):
        read_bag(tmp_path / "bag")[contract.JOINT_STATES.name]
    with pytest.raises(BagError, match="topic /clock is not in the bag"):
        read_bag(tmp_path / "bag", topics=[contract.CLOCK_TOPIC.name])
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "bag", {TOPIC: SUITE_TOPICS[TOPIC]})
    with pytest.raises(BagError, match="unknown message type 'std_msgs/msg/Nope'"):
        BagWriter(tmp_path / "other", {"/x": ("std_msgs/msg/Nope", "reliable")})
    with pytest.raises(BagError, match="no .mcap file"):
        recover_bag(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "empty.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="nothing was flushed"):
        recover_bag(empty)


def test_joint_state_fields_and_join_by_stamp(tmp_path):
    types = TYPESTORE.types

    def joint_state(stamp_ns, names, position, effort=()):
        msg = types["sensor_msgs/msg/JointState"](
            header=types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                           nanosec=stamp_ns % 10**9),
                frame_id=""),
            name=names, position=np.array(position, float), velocity=np.array([], float),
            effort=np.array(effort, float))
        return TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")

    ref = contract.REFERENCE.name
    writer = BagWriter(tmp_path / "bag", {contract.JOINT_STATES.name: SUITE_TOPICS[contract.JOINT_STATES.name],
                                          ref: SUITE_TOPICS[ref]})
    # stamp 2 s + 1 ns is sent twice on the state topic: the last one counts in the join
    for stamp, q in ((1, [1.0, 2.0]), (2_000_000_001, [3.0, 4.0]), (2_000_000_001, [5.0, 6.0]),
                     (3_000_000_000, [7.0, 8.0])):
        writer.write(contract.JOINT_STATES.name, stamp, joint_state(stamp, ["a", "b"], q, [0.5, -0.5]))
    for stamp in (2_000_000_001, 3_000_000_000, 4_000_000_000):
        writer.write(ref, stamp, joint_state(stamp, ["b", "a"], [stamp * 1e-9, -1.0]))
    writer.close()
    bag = read_bag(tmp_path / "bag")
    states = bag[contract.JOINT_STATES.name]
    np.testing.assert_array_equal(states.stamp_ns, [1, 2_000_000_001, 2_000_000_001,
                                                    3_000_000_000])
    assert np.isnan(states.velocity).all() and states.velocity.shape == (4, 2)
    tracking = join_tracking(bag)
    np.testing.assert_array_equal(tracking.t, [2.000000001, 3.0])
    np.testing.assert_array_equal(tracking.q, [[5.0, 6.0], [7.0, 8.0]])
    np.testing.assert_array_equal(tracking.q_d, [[-1.0, 2.000000001], [-1.0, 3.0]])
    np.testing.assert_array_equal(tracking.tau, [[0.5, -0.5], [0.5, -0.5]])


def test_inconsistent_joint_names_are_reported(tmp_path):
    types = TYPESTORE.types

    def joint_state(names):
        msg = types["sensor_msgs/msg/JointState"](
            header=types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
            name=names, position=np.zeros(len(names)), velocity=np.zeros(0),
            effort=np.zeros(0))
        return TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")

    writer = BagWriter(tmp_path / "bag", {contract.JOINT_STATES.name: SUITE_TOPICS[contract.JOINT_STATES.name]})
    writer.write(contract.JOINT_STATES.name, 0, joint_state(["a", "b"]))
    writer.write(contract.JOINT_STATES.name, 1, joint_state(["a", "c"]))
    writer.close()
    with pytest.raises(BagError, match=r"/joint_states: message 1: joint names \['a', 'c'\]"):
        read_bag(tmp_path / "bag")
