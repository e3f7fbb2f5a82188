"""The graph's process list has one source, `v2x graph` (the composition `v2x experiment`
starts): launch.py and the ros2 launch file start exactly what it prints. No DDS."""

import importlib.util
import json
import subprocess
import sys
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "launch_scripts"))

from launch import Graph, GraphSpec  # noqa: E402


def v2x_graph(bin_dir, *args):
    r = subprocess.run([str(bin_dir / "v2x"), "graph", *args], capture_output=True, text=True, check=True)
    return json.loads(r.stdout)


def test_v2x_graph_composes_the_modes(bin_dir):
    names = lambda plan: [p["name"] for p in plan]
    iign = v2x_graph(bin_dir, "--vehicles", "2", "--mode", "iign", "--dt-safe", "2")
    assert names(iign) == ["group_divider", "vehicle_agent_cav0", "vehicle_agent_cav1", "rsu_negotiator",
                           "action_planner", "graph_visualizer", "bridge"]
    divider, agent = iign[0], iign[1]
    assert divider["args"] == [], "the divider takes no decision options"
    assert agent["args"][:4] == ["--mode", "iign", "--dt-safe", "2"]
    assert iign[-2]["args"] == [], "the visualizer takes no options"
    assert iign[-1]["args"][:2] == ["--expect-subscribers", "6"]
    assert names(v2x_graph(bin_dir, "--vehicles", "3", "--mode", "fcfs")) == [
        "group_divider", "rsu_negotiator", "action_planner", "graph_visualizer", "bridge"]
    assert names(v2x_graph(bin_dir, "--vehicles", "3", "--mode", "idm")) == ["bridge"]
    bad = subprocess.run([str(bin_dir / "v2x"), "graph", "--vehicles", "2", "--mode", "fast"],
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "fast" in bad.stderr


def test_launch_py_starts_what_v2x_graph_prints(bin_dir, tmp_path):
    spec = GraphSpec(vehicles=3, seed=4, mode="ign", domain_id=7, bin_dir=bin_dir, log_dir=tmp_path,
                     out=tmp_path / "e.json", dt_safe=1.25, reasoner="rule",
                     node_args=["--log-level", "debug"], bridge_args=["--linger", "0.2"])
    g = Graph(spec)
    plan = v2x_graph(bin_dir, "--vehicles", "3", "--seed", "4", "--mode", "ign", "--domain-id", "7",
                     "--bin-dir", str(bin_dir), "--bridge", str(Path(sys.executable).parent / "v2x-bridge"),
                     "--out", str(tmp_path / "e.json"), "--dt-safe", "1.25", "--reasoner", "rule",
                     "--node-arg=--log-level", "--node-arg=debug", "--bridge-arg=--linger", "--bridge-arg=0.2")
    argv = lambda p: [p["program"], *p["args"]]
    assert g.node_commands() == [(p["name"], argv(p)) for p in plan[:-1]]
    assert g.bridge_command() == argv(plan[-1])


def test_the_ros2_launch_file_starts_what_v2x_graph_prints(bin_dir, monkeypatch):
    # No `launch` package here (no ROS 2 install): stand-ins that keep what they are given.
    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Config:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    fake = {"launch": types.ModuleType("launch"), "launch.actions": types.ModuleType("launch.actions"),
            "launch.substitutions": types.ModuleType("launch.substitutions")}
    fake["launch"].LaunchDescription = Action
    for name in ("DeclareLaunchArgument", "ExecuteProcess", "OpaqueFunction", "Shutdown"):
        setattr(fake["launch.actions"], name, Action)
    fake["launch.substitutions"].LaunchConfiguration = Config
    for name, module in fake.items():
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setenv("ROS_DOMAIN_ID", "9")
    spec = importlib.util.spec_from_file_location("v2x_graph_launch", ROOT / "launch_scripts" / "v2x_graph.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    params = str(ROOT / "launch_scripts" / "params" / "v2x_graph.yaml")
    context = {"vehicles": "2", "mode": "ivd", "bin_dir": str(bin_dir), "node_args": "", "with_bridge": "true",
               "seed": "3", "bridge_args": "", "params_file": params}
    actions = module._processes(context)
    plan = v2x_graph(bin_dir, "--vehicles", "2", "--seed", "3", "--mode", "ivd", "--domain-id", "9",
                     "--bin-dir", str(bin_dir))
    ros_args = ["--ros-args", "--params-file", params]
    assert [a.kwargs["cmd"] for a in actions] == [[p["program"], *p["args"], *ros_args] for p in plan[:-1]] + [
        [plan[-1]["program"], *plan[-1]["args"]]]
    assert [a.kwargs["name"] for a in actions] == [p["name"] for p in plan]
    context["with_bridge"] = "false"
    assert len(module._processes(context)) == len(plan) - 1
