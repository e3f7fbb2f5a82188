"""Rust (ros2-client, crate v2x-msgs) and rclpy agree on every message type, byte for byte.

For each type, rclpy publishes a filled message to the Rust echo (`v2x-msgs-echo`), which
decodes it, prints its own CDR encoding of the decoded value and publishes it back:
- the value rclpy gets back equals the one it sent (Rust reads and writes rclpy's layout);
- Rust's bytes equal `rclpy.serialization.serialize_message` of the same value, except
  for the content of padding bytes, which Fast CDR leaves uninitialised.
The definitions Rust embeds (for MCAP recording) are compared with what rosbag2 would
store, and decoded by two independent readers (rosbags, mcap-ros2-support).
"""

import json
import math
import os
import pathlib
import queue
import re
import signal
import subprocess
import tempfile
import threading
import time

import pytest
import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from cdr_layout import compare
from conftest import ROOT, run
from msg_values import Filler

V2X_MSG_DIR = ROOT / "msgs" / "v2x_msgs" / "msg"
VENDOR_DIR = ROOT / "msgs" / "rust" / "vendor"
TIMEOUT = 20.0


def _type_names() -> list[str]:
    names = [f"v2x_msgs/msg/{p.stem}" for p in V2X_MSG_DIR.glob("*.msg")]
    names += [f"{p.parent.parent.name}/msg/{p.stem}" for p in VENDOR_DIR.glob("*/msg/*.msg")]
    return sorted(names)


TYPE_NAMES = _type_names()


def _message_class(type_name: str):
    package, _, name = type_name.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)


class Echo:
    """The Rust echo process; its stdout JSON lines arrive on a queue."""

    def __init__(self, binary: pathlib.Path, env: dict, prefix: str):
        self.prefix = prefix
        # A file, not a pipe: nobody drains stderr while the test runs.
        self.stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(
            [str(binary), "--prefix", prefix],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
            text=True,
        )
        self.events: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.ready = self.next_event("ready")

    def _read(self):
        for line in self.proc.stdout:
            self.events.put(json.loads(line))

    def next_event(self, kind: str, type_name: str | None = None) -> dict:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"echo exited {self.proc.returncode}: {self.stderr_text()}")
            try:
                event = self.events.get(timeout=0.2)
            except queue.Empty:
                continue
            if event["event"] == "error":
                raise AssertionError(f"echo could not decode: {event}")
            if event["event"] == kind and (type_name is None or event["type"] == type_name):
                return event
        raise AssertionError(f"no {kind} event for {type_name} within {TIMEOUT} s")

    def stderr_text(self) -> str:
        self.stderr.seek(0)
        return self.stderr.read()

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise


@pytest.fixture(scope="module")
def echo(bin_dir, ros_env):
    e = Echo(bin_dir / "v2x-msgs-echo", ros_env, f"/v2x_echo_{os.getpid()}")
    yield e
    assert e.stop() == 0, "the echo must exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def py_node(rclpy_context):
    node = rclpy.create_node("v2x_interop_test", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def _spin_until(executor, condition, what: str):
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        if condition():
            return
        executor.spin_once(timeout_sec=0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _send_to_echo(echo, py_node, msg, is_echo=None) -> tuple:
    """Publishes `msg` to the echo; returns (the value echoed back, Rust's CDR bytes).

    The echo's output is transient local, so a new subscription may first get what an
    earlier test sent: the echo is the first value for which `is_echo` (default: equal to
    `msg`) holds."""
    is_echo = is_echo or (lambda m: m == msg)
    node, executor = py_node
    cls = type(msg)
    type_name = f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"
    base = f"{echo.prefix}/{type_name.split('/')[0]}/{cls.__name__}"
    # As the echo's: transient local, so that a sample written before the other end has
    # matched it (discovery is not symmetric in time) is still delivered.
    qos = QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    received = []
    pub = node.create_publisher(cls, f"{base}/in", qos)
    sub = node.create_subscription(cls, f"{base}/out", received.append, qos)
    try:
        _spin_until(
            executor,
            lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0,
            f"discovery of the echo's {type_name} endpoints",
        )
        pub.publish(msg)
        event = echo.next_event("received", type_name)
        _spin_until(executor, lambda: any(map(is_echo, received)), f"the echoed {type_name}")
    finally:
        node.destroy_publisher(pub)
        node.destroy_subscription(sub)
    return next(filter(is_echo, received)), bytes.fromhex(event["cdr"])


def test_echo_covers_every_type_on_the_private_domain(echo, domain_id):
    assert sorted(echo.ready["types"]) == TYPE_NAMES
    assert echo.ready["domain_id"] == domain_id


def test_rust_node_and_topics_show_in_the_rclpy_graph(echo, py_node):
    node, executor = py_node
    want_topic = f"{echo.prefix}/v2x_msgs/VehicleStateArray/in"

    def visible():
        names = node.get_node_names_and_namespaces()
        topics = dict(node.get_topic_names_and_types())
        return ("v2x_msgs_echo", "/") in names and want_topic in topics

    _spin_until(executor, visible, "the echo node in the graph")
    topics = dict(node.get_topic_names_and_types())
    assert topics[want_topic] == ["v2x_msgs/msg/VehicleStateArray"]
    assert topics[f"{echo.prefix}/std_msgs/Header/out"] == ["std_msgs/msg/Header"]


@pytest.mark.parametrize("type_name", TYPE_NAMES)
def test_round_trip_and_bytes(type_name, echo, py_node):
    cls = _message_class(type_name)
    sent = Filler(seed=len(type_name)).fill(cls())
    assert sent != cls(), "the filled value must differ from the default"
    _, rust_bytes = _send_to_echo(echo, py_node, sent)
    problems = compare(rust_bytes, serialize_message(sent), sent)
    assert not problems, "\n".join(problems)


def test_nan_and_empty_values_survive(echo, py_node):
    """NaN (e.g. an undefined silhouette) and empty sequences, which the filler avoids."""
    from v2x_msgs.msg import GroupAssignment

    sent = GroupAssignment(silhouette=math.nan, k=0, division_id=7)
    got, rust_bytes = _send_to_echo(echo, py_node, sent, lambda m: m.division_id == 7)
    assert math.isnan(got.silhouette) and got.groups == [] and got.k == 0
    assert not compare(rust_bytes, serialize_message(sent), sent)


def test_vendored_definitions_equal_the_installed_ones():
    files = sorted(VENDOR_DIR.glob("*/msg/*.msg"))
    assert files
    for path in files:
        package = path.parent.parent.name
        installed = pathlib.Path(get_package_share_directory(package)) / "msg" / path.name
        assert path.read_bytes() == installed.read_bytes(), f"{path} differs from {installed}"


# rosbag2's LocalMessageDefinitionSource, transcribed: field types are found with a
# regular expression, dependencies are a sorted set, each written once, depth first.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string"}


def _rosbag2_definition(type_name: str) -> str:
    seen = set()

    def text_of(name):
        package, *_, msg = name.split("/")
        return (pathlib.Path(get_package_share_directory(package)) / "msg" / f"{msg}.msg").read_text()

    def append(name):
        package = name.split("/")[0]
        text = text_of(name)
        deps = set()
        for t in _FIELD_TYPE.findall(text):
            if t not in _PRIMITIVES:
                deps.add(t if "/" in t else f"{package}/{t}")
        out = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + "=" * 80 + "\nMSG: " + dep + "\n" + append(dep)
        return out

    return append(type_name)


@pytest.fixture(scope="module")
def definitions(bin_dir):
    return json.loads(run([str(bin_dir / "v2x-msgs-echo"), "--definitions"]).stdout)


def test_definitions_are_what_rosbag2_stores(definitions):
    assert sorted(definitions) == TYPE_NAMES
    for type_name, text in definitions.items():
        assert text == _rosbag2_definition(type_name), type_name


def test_definitions_parse_in_rosbags(definitions):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    for type_name, text in definitions.items():
        store.register(get_types_from_msg(text, type_name))
    for type_name, text in definitions.items():
        cls = _message_class(type_name)
        fields = list(cls.get_fields_and_field_types())
        assert [f[0] for f in store.fielddefs[type_name][1]] == fields, type_name


def test_rust_bytes_decode_with_mcap_ros2(definitions, echo, py_node):
    """The bytes Rust produced for a nested message decode, with Rust's definition text,
    in mcap-ros2-support's dynamic decoder to the values rclpy sent."""
    from mcap_ros2._dynamic import generate_dynamic

    from v2x_msgs.msg import VehicleStateArray

    sent = Filler(seed=3).fill(VehicleStateArray())
    _, rust_bytes = _send_to_echo(echo, py_node, sent)
    type_name = "v2x_msgs/msg/VehicleStateArray"
    decoder = generate_dynamic(type_name, definitions[type_name])[type_name]
    decoded = decoder(rust_bytes)
    assert decoded.step == sent.step
    assert decoded.header.frame_id == sent.header.frame_id
    assert decoded.header.stamp.nanosec == sent.header.stamp.nanosec
    assert [v.id for v in decoded.vehicles] == [v.id for v in sent.vehicles]
    assert [v.route_s for v in decoded.vehicles] == [v.route_s for v in sent.vehicles]
    assert [v.crashed for v in decoded.vehicles] == [v.crashed for v in sent.vehicles]


def test_sigint_logs_to_rosout_and_exits_cleanly(bin_dir, ros_env, py_node):
    from rcl_interfaces.msg import Log

    node, executor = py_node
    logs = []
    # Transient local, like the rosout writers, so the echo's startup line arrives even if
    # the writer matches this reader after writing it.
    qos = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sub = node.create_subscription(Log, "/rosout", logs.append, qos)

    def logged(text):
        return lambda: any(m.name == "v2x_msgs_echo" and text in m.msg for m in logs)

    try:
        second = Echo(bin_dir / "v2x-msgs-echo", ros_env, f"/v2x_echo_stop_{os.getpid()}")
        # Its own startup line: the module's echo logs one too.
        _spin_until(executor, logged(f"types under {second.prefix} on domain"), "the startup log")
        assert second.stop() == 0
        _spin_until(executor, logged("shutting down (Interrupt)"), "the shutdown log on /rosout")
        assert "ERROR" not in second.stderr_text()
    finally:
        node.destroy_subscription(sub)
