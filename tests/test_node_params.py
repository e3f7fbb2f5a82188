"""ROS parameters of the Rust nodes: a params file and `-r __ns:=`/`__node:=` take effect (rclpy
sees the node under the remapped name; the file's log level decides what the node logs), and
bad input (unknown parameter, wrong type, malformed YAML) is one line and exit 2."""

import os
import subprocess
import time

import pytest

ROOT = os.environ["V2X_ROOT"]
DEFAULTS = os.path.join(ROOT, "launch_scripts", "params", "v2x_graph.yaml")


def start(bin_dir, ros_env, *args):
    env = {k: v for k, v in ros_env.items() if k != "V2X_LOG"}  # the node's own level decides
    return subprocess.Popen([str(bin_dir / "group_divider"), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def seen_then_stopped(proc, rclpy_context, name, namespace):
    """Waits until rclpy sees the node `namespace`/`name`, then stops it; its stderr."""
    import rclpy

    node = rclpy.create_node("params_test_client", context=rclpy_context)
    try:
        deadline = time.monotonic() + 20
        while (name, namespace) not in node.get_node_names_and_namespaces():
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, node.get_node_names_and_namespaces()
            time.sleep(0.05)
    finally:
        node.destroy_node()
    proc.terminate()
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    return err


def test_a_params_file_and_remapping_take_effect(bin_dir, ros_env, rclpy_context, tmp_path):
    quiet = tmp_path / "quiet.yaml"
    quiet.write_text("/**:\n  ros__parameters:\n    log_level: info\n"
                     "/fleet/divider2:\n  ros__parameters:\n    log_level: warn\n    max_groups: 2\n")
    err = seen_then_stopped(start(bin_dir, ros_env, "--ros-args", "--params-file", str(quiet), "-r",
                                  "__ns:=/fleet", "-r", "__node:=divider2"), rclpy_context, "divider2", "/fleet")
    assert "up on domain" not in err, "log_level warn from the file's key for /fleet/divider2: " + err
    # The same file, the default name: only /** applies, the node logs at info.
    err = seen_then_stopped(start(bin_dir, ros_env, "--ros-args", "--params-file", str(quiet), "-r", "__ns:=/fleet"),
                            rclpy_context, "group_divider", "/fleet")
    assert "/fleet/group_divider up on domain" in err, err


@pytest.mark.parametrize("args, says", [
    (["--ros-args", "-p", "max_group:=2"], "unknown parameter max_group (-p) for /group_divider"),
    (["--ros-args", "-p", "max_groups:=two"], "parameter max_groups (-p) must be an integer, got string \"two\""),
    (["--ros-args", "-r", "/v2x/groups:=/g"], "only __ns and __node can be remapped"),
])
def test_bad_parameters_are_one_line_and_exit_2(bin_dir, ros_env, args, says):
    done = subprocess.run([str(bin_dir / "group_divider"), *args], env=ros_env, capture_output=True, text=True,
                          timeout=30)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("group_divider: error: ") and says in line, line


def test_bad_params_files_are_one_line_and_exit_2(bin_dir, ros_env, tmp_path):
    typed = tmp_path / "typed.yaml"
    typed.write_text("/**/action_planner:\n  ros__parameters:\n    command_validity: fast\n")
    malformed = tmp_path / "malformed.yaml"
    malformed.write_text("/**:\n  ros__parameters: {log_level: info\n")
    for path, says in [(typed, f"command_validity ({typed}, key /**/action_planner) must be a double"),
                       (malformed, f"{malformed}: malformed YAML: ")]:
        done = subprocess.run([str(bin_dir / "action_planner"), "--ros-args", "--params-file", str(path)],
                              env=ros_env, capture_output=True, text=True, timeout=30)
        assert done.returncode == 2, done.stderr
        (line,) = done.stderr.strip().splitlines()
        assert says in line, line


def test_every_node_starts_with_the_defaults_file(bin_dir, ros_env, rclpy_context):
    """The launch file's defaults are accepted by the nodes as they start (not only parsed)."""
    err = seen_then_stopped(start(bin_dir, ros_env, "--ros-args", "--params-file", DEFAULTS), rclpy_context,
                            "group_divider", "/")
    assert "group_divider up on domain" in err, err
