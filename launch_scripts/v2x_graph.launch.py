"""ros2 launch file for the v2x graph: group_divider, one vehicle_agent per vehicle,
rsu_negotiator and action_planner (the Rust executables of nodes/graph), and optionally
the highway-env bridge. For users with a full ROS 2 Jazzy install (the `launch`
package); without one, use launch_scripts/launch.sh.

  ros2 launch launch_scripts/v2x_graph.launch.py vehicles:=4 mode:=iign
  ros2 launch launch_scripts/v2x_graph.launch.py vehicles:=8 mode:=ign with_bridge:=true seed:=3

Arguments: vehicles (ids cav0..cav{N-1}, as the bridge names them), mode
(ivd|ign|iign|fcfs|optimal), bin_dir (default: target/release next to this file),
node_args (more options for every Rust node, one string), with_bridge (false),
seed and bridge_args (for the bridge). The domain is ROS_DOMAIN_ID, which every node
honours. With the bridge, the launch ends when the episode does.
"""

import os
import shlex

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _processes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)
    vehicles = int(arg("vehicles"))
    if vehicles < 1:
        raise ValueError("vehicles must be at least 1")
    bin_dir = arg("bin_dir")
    common = ["--mode", arg("mode"), *shlex.split(arg("node_args"))]
    node = lambda exe, name, *extra: ExecuteProcess(
        cmd=[os.path.join(bin_dir, exe), *extra, *common], name=name, output="screen",
        sigterm_timeout="3")
    processes = [node("group_divider", "group_divider")]
    processes += [node("vehicle_agent", f"vehicle_agent_cav{i}", "--vehicle-id", f"cav{i}")
                  for i in range(vehicles)]
    processes += [node("rsu_negotiator", "rsu_negotiator"), node("action_planner", "action_planner")]
    if arg("with_bridge").lower() in ("true", "1", "yes"):
        pythonpath = os.pathsep.join(p for p in (os.path.join(ROOT, "bridge_py"), os.environ.get("PYTHONPATH")) if p)
        processes.append(ExecuteProcess(
            cmd=["python3", "-m", "v2x_bridge.node", "--vehicles", str(vehicles), "--seed", arg("seed"),
                 "--expect-subscribers", str(len(processes)), *shlex.split(arg("bridge_args"))],
            name="bridge", output="screen", additional_env={"PYTHONPATH": pythonpath},
            on_exit=[Shutdown(reason="the episode is over")]))
    return processes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("vehicles", default_value="4", description="number of vehicles (cav0..)"),
        DeclareLaunchArgument("mode", default_value="iign", description="ivd, ign, iign, fcfs or optimal"),
        DeclareLaunchArgument("bin_dir", default_value=os.path.join(ROOT, "target", "release"),
                              description="directory of the Rust executables"),
        DeclareLaunchArgument("node_args", default_value="", description="more options for every Rust node"),
        DeclareLaunchArgument("with_bridge", default_value="false", description="also run the bridge"),
        DeclareLaunchArgument("seed", default_value="0", description="episode seed (bridge)"),
        DeclareLaunchArgument("bridge_args", default_value="", description="more options for the bridge"),
        OpaqueFunction(function=_processes),
    ])
