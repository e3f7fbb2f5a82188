"""The Foxglove layout (launch_scripts/foxglove/v2x_layout.json) names only topics the graph
publishes (docs/TOPICS.md, which a Rust unit test checks against nodes/ros/src/topics.rs),
and its message paths only fields those topics' types have. No DDS."""

import json
import re

from conftest import ROOT

LAYOUT = ROOT / "launch_scripts" / "foxglove" / "v2x_layout.json"


def graph_topics() -> dict[str, str]:
    """Topic -> type from the table of docs/TOPICS.md."""
    rows = re.findall(r"^\| `(/[^`]+)` \| `([^`]+)` \|", (ROOT / "docs" / "TOPICS.md").read_text(), re.M)
    return dict(rows)


def msg_file(type_name: str):
    """The .msg file of `pkg/msg/Name`."""
    package, _, name = type_name.split("/")
    base = ROOT / "msgs" / "v2x_msgs" if package == "v2x_msgs" else ROOT / "msgs" / "rust" / "vendor" / package
    return base / "msg" / f"{name}.msg"


def fields(type_name: str) -> dict[str, str]:
    """Field name -> element type (`pkg/msg/Name`, or a primitive) of `pkg/msg/Name`."""
    package = type_name.split("/")[0]
    out = {}
    for line in msg_file(type_name).read_text().splitlines():
        words = line.split("#")[0].split()
        if len(words) < 2 or "=" in words[0] or "=" in words[1]:
            continue  # blank, comment or constant
        ty, field = re.sub(r"\[.*\]$", "", words[0]), words[1]
        if ty[0].isupper():
            ty = f"{package}/{ty}"
        out[field] = ty.replace("/", "/msg/", 1) if "/" in ty else ty
    return out


def check_path(path: str, topics: dict[str, str]) -> str:
    """Checks a Foxglove message path (`/topic.field[:]{id=="x"}.field`) field by field;
    returns its topic."""
    topic, _, rest = path.partition(".")
    assert topic in topics, f"{path}: {topic} is not a topic of the graph"
    ty = topics[topic]
    for part in filter(None, rest.split(".")):
        field = re.match(r"^(\w+)", part).group(1)
        known = fields(ty)
        assert field in known, f"{path}: {ty} has no field {field}"
        ty = known[field]
        # A filter names a field of the array's element type.
        for key in re.findall(r"\{(\w+)==", part):
            assert key in fields(ty), f"{path}: {ty} has no field {key}"
    return topic


def test_the_layout_names_only_topics_and_fields_the_graph_publishes():
    layout = json.loads(LAYOUT.read_text())
    topics = graph_topics()
    assert "/v2x/markers" in topics and "/diagnostics" in topics
    panels = layout["configById"]
    named = set()
    for panel_id, config in panels.items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            named |= set(config["topics"])
            assert config["followTf"] == "map"
        elif kind == "Plot":
            assert config["paths"], panel_id
            named |= {check_path(p["value"], topics) for p in config["paths"]}
        elif kind == "Table":
            named.add(check_path(config["topicPath"], topics))
        elif kind == "DiagnosticSummary":
            named.add(config["topicToRender"])
        else:
            raise AssertionError(f"{panel_id}: a panel kind this test does not check")
    assert named <= set(topics), named - set(topics)
    assert {"/v2x/markers", "/v2x/vehicle_states", "/v2x/negotiation/records", "/diagnostics"} <= named
    # Every panel is placed in the layout tree, and the tree names no other panel.
    placed = set(re.findall(r'"(\w+![\w-]+)"', json.dumps(layout["layout"])))
    assert placed == set(panels)


def test_the_path_check_refuses_what_the_graph_does_not_have():
    topics = graph_topics()
    for bad in ('/v2x/vehicle_state.vehicles[:].speed', '/v2x/vehicle_states.vehicles[:].velocity',
                '/v2x/vehicle_states.vehicles[:]{name=="cav0"}.speed'):
        try:
            check_path(bad, topics)
        except AssertionError:
            continue
        raise AssertionError(f"{bad} passed")
