"""The recorder writes rosbag2-compatible MCAP that two independent readers understand.

Test idea: an rclpy node publishes messages with known, non-trivial field values on every
topic the recorder records (the v2x topics and /clock from `recorder --list`, plus log
lines on /rosout), and a raw rclpy subscription keeps the bytes that went over the wire.
The recorder is stopped with SIGINT. Then
- `rosbags` opens the bag directory, builds its typestore only from the schemas in the
  file and deserialises every message;
- `mcap` + `mcap-ros2-support` read the file and decode every message;
and both must give back exactly the published values, the counts must match, and the
stored bytes must be the bytes received.
"""

import dataclasses
import json
import signal
import subprocess
import time

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from conftest import run
from msg_values import Filler

MESSAGES_PER_TOPIC = 3
LOG_MARKERS = [f"recorder test marker {i}" for i in range(3)]


def recorder_topics(bin_dir, ros_env):
    out = run([str(bin_dir / "recorder"), "--output", "/nonexistent/unused", "--list"], env=ros_env)
    return [json.loads(line) for line in out.stdout.splitlines()]


def qos_of(topic) -> QoSProfile:
    return QoSProfile(
        # Deep enough that no sample is replaced before the recorder acknowledged it.
        history=HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE if topic["reliable"] else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if topic["transient_local"]
        else DurabilityPolicy.VOLATILE,
    )


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def plain(value):
    """rosbags / mcap_ros2 message objects and numpy arrays as plain Python values."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if dataclasses.is_dataclass(value):
        # rosbags lists the constants (upper case, unlike ROS 2 field names) as fields too.
        return {
            f.name: plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if f.name != "__msgtype__" and not f.name.isupper()
        }
    slots = getattr(type(value), "__slots__", None)
    if slots:
        return {k: plain(getattr(value, k)) for k in slots if not k.startswith("_")}
    return value


def get_message(type_name: str):
    """The rclpy class of `pkg/msg/Type`, with the type support of every message of its
    package loaded (rclpy loads it only for the published type, not for nested ones)."""
    from rclpy.type_support import check_for_type_support

    package, _, name = type_name.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    for attr in dir(module):
        cls = getattr(module, attr)
        if isinstance(cls, type) and hasattr(cls, "_TYPE_SUPPORT"):
            check_for_type_support(cls)
    return getattr(module, name)


def expected(value):
    """An rclpy message as plain Python values (field names as in the .msg file)."""
    if hasattr(value, "get_fields_and_field_types"):
        # A lone `byte` (octet) is a 1-byte bytes in rclpy and an integer in the readers.
        return {
            k: ord(getattr(value, k)) if t == "octet" else expected(getattr(value, k))
            for k, t in value.get_fields_and_field_types().items()
        }
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [expected(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


@pytest.fixture(scope="module")
def recording(tmp_path_factory, bin_dir, ros_env, rclpy_context):
    """Records one published batch of every type, stopped with SIGINT."""
    topics = recorder_topics(bin_dir, ros_env)
    bag = tmp_path_factory.mktemp("rec") / "bag"
    recorder = subprocess.Popen(
        [str(bin_dir / "recorder"), "--output", str(bag), "--flush-interval", "0.2"],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    node = rclpy.create_node("recorder_test_publisher", context=rclpy_context)
    executor = rclpy.executors.SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    published = {}  # topic -> [rclpy message]
    wire = {}  # topic -> [bytes received by a raw rclpy subscription]
    try:
        publishers = {}
        for i, t in enumerate(t for t in topics if t["name"] != "/rosout"):
            cls = get_message(t["type"])
            publishers[t["name"]] = node.create_publisher(cls, t["name"], qos_of(t))
            wire[t["name"]] = []
            node.create_subscription(
                cls, t["name"], lambda b, name=t["name"]: wire[name].append(b), qos_of(t), raw=True
            )
            published[t["name"]] = [
                Filler(seed=MESSAGES_PER_TOPIC * i + k).fill(cls()) for k in range(MESSAGES_PER_TOPIC)
            ]

        def matched():
            executor.spin_once(timeout_sec=0.05)
            # The recorder's reader and our own raw subscription.
            return all(p.get_subscription_count() >= 2 for p in publishers.values())

        wait_for(matched, 20, "the recorder's subscriptions")
        time.sleep(0.5)
        for name, msgs in published.items():
            for msg in msgs:
                publishers[name].publish(msg)
                executor.spin_once(timeout_sec=0.005)
        for marker in LOG_MARKERS:
            node.get_logger().info(marker)
        want = {name: len(m) for name, m in published.items()}
        wait_for(
            lambda: executor.spin_once(timeout_sec=0.05)
            or all(len(wire[n]) >= c for n, c in want.items()),
            20,
            "the raw subscriptions",
        )
        time.sleep(1.0)
        recorder.send_signal(signal.SIGINT)
        _, stderr = recorder.communicate(timeout=30)
        assert recorder.returncode == 0, stderr
    finally:
        if recorder.poll() is None:
            recorder.kill()
        node.destroy_node()
    return {"bag": bag, "published": published, "wire": wire, "topics": topics, "stderr": stderr}


def test_rosbags_reads_every_message_with_the_files_own_definitions(recording):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    with Reader(recording["bag"]) as reader:
        typestore = get_typestore(Stores.EMPTY)
        types = {}
        for conn in reader.connections:
            assert conn.msgdef.data, conn.topic
            types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        typestore.register(types)

        got = {}
        logs = []
        for conn, _timestamp, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/rosout":
                logs.append(msg.msg)
            else:
                got.setdefault(conn.topic, []).append(plain(msg))

        for name, msgs in recording["published"].items():
            assert got.get(name) == [expected(m) for m in msgs], name
        assert set(got) == set(recording["published"])
        for marker in LOG_MARKERS:
            assert marker in logs

        # metadata.yaml agrees with the file.
        counts = {c.topic: c.msgcount for c in reader.connections}
        for name, msgs in recording["published"].items():
            assert counts[name] == len(msgs)
        assert reader.message_count == sum(counts.values())
        assert reader.duration > 0
        for conn in reader.connections:
            assert conn.ext.serialization_format == "cdr"
            assert conn.ext.offered_qos_profiles, conn.topic


def test_mcap_ros2_decodes_every_message(recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = recording["bag"].glob("*.mcap")
    assert mcap_file.name == "bag_0.mcap"
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count > 0
        assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
        metas = list(reader.iter_metadata())
        assert [m.name for m in metas] == ["rosbag2"]
        assert "topics_with_message_count" in metas[0].metadata["serialized_metadata"]

        got = {}
        raw = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            raw.setdefault(channel.topic, []).append(message.data)
            if channel.topic != "/rosout":
                got.setdefault(channel.topic, []).append(plain(decoded))
            assert message.publish_time <= message.log_time + 5_000_000_000

    for name, msgs in recording["published"].items():
        assert got.get(name) == [expected(m) for m in msgs], name
        # The bag holds exactly the serialized messages a raw rclpy subscription (that is,
        # rmw, what rosbag2 records) received, alignment padding bytes included.
        assert sorted(raw[name]) == sorted(recording["wire"][name]), name
        assert len(raw[name][0]) == len(serialize_message(msgs[0])), name


def test_bag_info_matches_what_was_published(recording, bin_dir):
    out = run([str(bin_dir / "v2x"), "bag", "info", str(recording["bag"]), "--json"])
    info = json.loads(out.stdout)
    counts = {t["name"]: t["message_count"] for t in info["topics"]}
    for name, msgs in recording["published"].items():
        assert counts[name] == len(msgs)
    assert info["truncated"] is None and info["has_metadata_yaml"]


class StreamingPublisher:
    """Publishes NegotiationRecords with round = 0, 1, 2, ... at about 100 Hz."""

    TOPIC = "/v2x/negotiation/records"

    def __init__(self, rclpy_context, topic_qos):
        import threading

        from v2x_msgs.msg import NegotiationRecord

        self.cls = NegotiationRecord
        self.node = rclpy.create_node("recorder_test_stream", context=rclpy_context)
        self.pub = self.node.create_publisher(NegotiationRecord, self.TOPIC, topic_qos)
        self.sent = 0
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)

    def start(self, bin_dir, bag):
        """Publishes until the recorder has written some messages to disk."""
        wait_for(lambda: self.pub.get_subscription_count() >= 1, 20, "the recorder")
        self.thread.start()

        def on_disk():
            if not list(bag.glob("*.mcap")):
                return False
            out = run([str(bin_dir / "v2x"), "bag", "info", str(bag), "--json"])
            return json.loads(out.stdout)["message_count"] >= 20

        wait_for(on_disk, 30, "20 messages in the bag file")

    def _run(self):
        while self.running:
            self.pub.publish(self.cls(round=self.sent, request=f"round {self.sent}", reply="ok"))
            self.sent += 1
            time.sleep(0.01)

    def stop(self):
        self.running = False
        self.thread.join(timeout=5)
        self.node.destroy_node()


def start_recorder(bin_dir, ros_env, bag, *args):
    return subprocess.Popen(
        [str(bin_dir / "recorder"), "--output", str(bag), "--topic", StreamingPublisher.TOPIC, *args],
        env=ros_env,
        stderr=subprocess.PIPE,
        text=True,
    )


def rounds_in(bag):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    with Reader(bag) as reader:
        (conn,) = reader.connections
        typestore = get_typestore(Stores.EMPTY)
        typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        rounds = [typestore.deserialize_cdr(raw, conn.msgtype).round for _, _, raw in reader.messages()]
        assert reader.message_count == len(rounds)
    return rounds


def topic_qos(bin_dir, ros_env, name):
    return qos_of(next(t for t in recorder_topics(bin_dir, ros_env) if t["name"] == name))


def test_sigint_mid_run_leaves_a_complete_readable_bag(tmp_path, bin_dir, ros_env, rclpy_context):
    from mcap.reader import make_reader

    bag = tmp_path / "interrupted"
    recorder = start_recorder(bin_dir, ros_env, bag)
    stream = StreamingPublisher(rclpy_context, topic_qos(bin_dir, ros_env, StreamingPublisher.TOPIC))
    try:
        stream.start(bin_dir, bag)
        # Interrupt while messages are still flowing.
        recorder.send_signal(signal.SIGINT)
        _, stderr = recorder.communicate(timeout=30)
        assert recorder.returncode == 0, stderr
    finally:
        stream.stop()
        if recorder.poll() is None:
            recorder.kill()
    (mcap_file,) = bag.glob("*.mcap")
    data = mcap_file.read_bytes()
    assert data.endswith(b"\x89MCAP0\r\n"), "no end magic: the file was not finished"
    with open(mcap_file, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count >= 20
    # Every message up to the interruption, none lost in between (in receive order: a
    # reliable writer may deliver a sample sent while matching later).
    rounds = sorted(rounds_in(bag))
    assert rounds == list(range(rounds[0], rounds[0] + len(rounds)))
    assert len(rounds) == summary.statistics.message_count
    assert (bag / "metadata.yaml").is_file()


def test_sigkill_leaves_a_bag_readable_up_to_its_last_chunk_and_recoverable(
    tmp_path, bin_dir, ros_env, rclpy_context
):
    bag = tmp_path / "killed"
    recorder = start_recorder(bin_dir, ros_env, bag, "--flush-interval", "0.2")
    stream = StreamingPublisher(rclpy_context, topic_qos(bin_dir, ros_env, StreamingPublisher.TOPIC))
    try:
        stream.start(bin_dir, bag)
        time.sleep(0.5)
        recorder.kill()
        recorder.wait(timeout=10)
        sent_before_kill = stream.sent
    finally:
        stream.stop()
    assert not (bag / "metadata.yaml").exists()
    v2x = str(bin_dir / "v2x")
    info = json.loads(run([v2x, "bag", "info", str(bag), "--json"]).stdout)
    assert info["truncated"] is not None and not info["has_metadata_yaml"]
    # At most the last flush interval (0.2 s, about 20 messages) is lost.
    assert info["message_count"] >= sent_before_kill - 60, (info["message_count"], sent_before_kill)

    run([v2x, "bag", "recover", str(bag)])
    assert (bag / "metadata.yaml").is_file()
    assert list(bag.glob("*.mcap.damaged"))
    rounds = sorted(rounds_in(bag))
    assert len(rounds) == info["message_count"]
    assert rounds == list(range(rounds[0], rounds[0] + len(rounds)))
