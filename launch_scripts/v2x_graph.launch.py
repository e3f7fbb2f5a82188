"""ros2 launch file for the v2x graph: group_divider, one vehicle_agent per vehicle,
rsu_negotiator, action_planner and graph_visualizer (the Rust executables of nodes/graph,
the last one drawing /v2x/markers for Foxglove or RViz), and optionally
the highway-env bridge. For users with a full ROS 2 Jazzy install (the `launch`
package); without one, use launch_scripts/launch.sh.

  ros2 launch launch_scripts/v2x_graph.launch.py vehicles:=4 mode:=iign
  ros2 launch launch_scripts/v2x_graph.launch.py vehicles:=8 mode:=ign with_bridge:=true seed:=3

Arguments: vehicles (ids cav0..cav{N-1}, as the bridge names them), mode
(ivd|ign|iign|fcfs|optimal), bin_dir (default: target/release next to this file),
params_file (the nodes' ROS parameters, default params/v2x_graph.yaml beside this file),
node_args (more options for every Rust node, one string), with_bridge (false),
seed and bridge_args (for the bridge: `v2x-bridge` on PATH, e.g. the project's .venv).
The processes are those `v2x graph` prints (the composition `launch.sh` and
`v2x experiment` use too). The domain is ROS_DOMAIN_ID, which every node honours. With
the bridge, the launch ends when the episode does.
"""

import json
import os
import shlex
import subprocess

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _processes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)
    bin_dir = arg("bin_dir")
    with_bridge = arg("with_bridge").lower() in ("true", "1", "yes")
    # The one composition of the graph, shared with launch.py and `v2x experiment`.
    cmd = [os.path.join(bin_dir, "v2x"), "graph", "--vehicles", arg("vehicles"), "--seed", arg("seed"),
           "--mode", arg("mode"), "--domain-id", os.environ.get("ROS_DOMAIN_ID") or "0", "--bin-dir", bin_dir]
    cmd += [f"--node-arg={a}" for a in shlex.split(arg("node_args"))]
    cmd += [f"--bridge-arg={a}" for a in shlex.split(arg("bridge_args"))]
    r = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True)
    if r.returncode != 0:
        raise ValueError(r.stderr.strip())
    plan = json.loads(r.stdout)
    *nodes, bridge = plan
    # Every Rust node takes the graph's parameter file; the composition's flags win over it.
    ros_args = ["--ros-args", "--params-file", arg("params_file")]
    processes = [ExecuteProcess(cmd=[p["program"], *p["args"], *ros_args], name=p["name"], output="screen",
                                additional_env=dict(p["env"]), sigterm_timeout="3") for p in nodes]
    if with_bridge:
        processes.append(ExecuteProcess(
            cmd=[bridge["program"], *bridge["args"]], name="bridge", output="screen",
            additional_env=dict(bridge["env"]), on_exit=[Shutdown(reason="the episode is over")]))
    return processes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("vehicles", default_value="4", description="number of vehicles (cav0..)"),
        DeclareLaunchArgument("mode", default_value="iign", description="ivd, ign, iign, fcfs or optimal"),
        DeclareLaunchArgument("bin_dir", default_value=os.path.join(ROOT, "target", "release"),
                              description="directory of the Rust executables"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(HERE, "params", "v2x_graph.yaml"),
                              description="ROS parameters of the Rust nodes (rcl YAML, node-name keys)"),
        DeclareLaunchArgument("node_args", default_value="", description="more options for every Rust node"),
        DeclareLaunchArgument("with_bridge", default_value="false", description="also run the bridge"),
        DeclareLaunchArgument("seed", default_value="0", description="episode seed (bridge)"),
        DeclareLaunchArgument("bridge_args", default_value="", description="more options for the bridge"),
        OpaqueFunction(function=_processes),
    ])
