"""`v2x` finds its environment: run from another directory with a scrubbed environment (no
env.sh sourced), `v2x experiment` runs an episode through the real graph and `v2x graph`
gives every process what env.sh sets; without a checkout, or with one not set up, it
stops at once with exit 2 and one line saying what to do."""

import json
import os
import shutil
import subprocess

ROOT_ENV = ["PATH=/usr/bin:/bin", f"HOME={os.environ.get('HOME', '/root')}"]


def scrubbed(cmd, cwd, extra=(), timeout=60):
    """`cmd` from `cwd` with only PATH and HOME (and `extra`) in its environment."""
    return subprocess.run(["env", "-i", *ROOT_ENV, *extra, *map(str, cmd)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout)


def test_an_experiment_runs_from_elsewhere_without_env_sh(bin_dir, domain_id, tmp_path):
    out = tmp_path / "out"
    done = scrubbed([bin_dir / "v2x", "experiment", "--methods", "iign", "--vehicles", "2", "--seeds", "0",
                     "--jobs", "1", "--domain-base", domain_id + 2, "--out", out], cwd="/tmp", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "1 episodes, 0 failed" in done.stdout, done.stdout
    (episode,) = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert episode["failure"] is None and not episode["collision"], episode
    assert sorted(episode["cleared_vehicles"]) == ["cav0", "cav1"], episode


def test_graph_gives_its_processes_what_env_sh_sets(bin_dir, tmp_path):
    done = scrubbed([bin_dir / "v2x", "graph", "--vehicles", "1", "--mode", "fcfs"], cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    plan = json.loads(done.stdout)
    root = os.environ["V2X_ROOT"]
    for p in plan:
        env = dict(p["env"])
        assert env["V2X_ROOT"] == root, p["name"]
        assert env["PATH"].split(":")[0] == f"{root}/.venv/bin", env["PATH"]
        assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == f"{root}/launch_scripts/fastdds_profile.xml"
        assert f"{root}/build/colcon/install/v2x_msgs" in env["AMENT_PREFIX_PATH"].split(":")
    # Sourced already (as the tests are): nothing to add.
    sourced = subprocess.run([bin_dir / "v2x", "graph", "--vehicles", "1", "--mode", "fcfs"],
                             capture_output=True, text=True, check=True)
    assert all(p["env"] == [] for p in json.loads(sourced.stdout))


def one_line_exit_2(done):
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    return lines[0]


def test_no_checkout_no_set_up_checkout_exit_2_saying_what_to_run(bin_dir, tmp_path):
    alone = tmp_path / "bin"
    alone.mkdir()
    shutil.copy(bin_dir / "v2x", alone / "v2x")
    args = ["experiment", "--methods", "iign", "--vehicles", "2", "--seeds", "0", "--out", tmp_path / "o"]
    for command in (args, ["graph", "--vehicles", "2"]):
        line = one_line_exit_2(scrubbed([alone / "v2x", *command], cwd=tmp_path))
        assert "cannot find the v2x-coop checkout" in line and "set V2X_ROOT" in line, line
    assert not (tmp_path / "o").exists(), "nothing ran"
    # A checkout without the venv: env.sh's own message.
    (tmp_path / "launch_scripts").mkdir()
    shutil.copy(os.path.join(os.environ["V2X_ROOT"], "launch_scripts", "env.sh"), tmp_path / "launch_scripts")
    line = one_line_exit_2(scrubbed([alone / "v2x", *args], cwd="/tmp"))
    assert line == f"v2x: error: env.sh: {tmp_path} is not set up; run launch_scripts/setup.sh first", line
    # V2X_ROOT names it, or a directory that is no checkout.
    line = one_line_exit_2(scrubbed([bin_dir / "v2x", *args], cwd="/tmp", extra=[f"V2X_ROOT={tmp_path}"]))
    assert "run launch_scripts/setup.sh first" in line, line
    line = one_line_exit_2(scrubbed([bin_dir / "v2x", *args], cwd="/tmp", extra=[f"V2X_ROOT={alone}"]))
    assert line == f"v2x: error: V2X_ROOT={alone} is not a v2x-coop checkout (it has no launch_scripts/env.sh)"


def test_a_missing_program_stops_the_experiment_at_once(bin_dir, tmp_path, ros_env):
    done = subprocess.run([bin_dir / "v2x", "experiment", "--methods", "iign", "--vehicles", "2", "--seeds", "0",
                           "--bin-dir", tmp_path, "--out", tmp_path / "o"], env=ros_env, capture_output=True,
                          text=True, timeout=60)
    line = one_line_exit_2(done)
    assert line == (f"v2x: error: cannot start group_divider: no {tmp_path}/group_divider "
                    "(run launch_scripts/setup.sh, which builds it)"), line
