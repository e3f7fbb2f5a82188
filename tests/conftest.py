"""Shared fixtures: a private ROS domain, the project's binaries, rclpy on that domain."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _require_env():
    if "V2X_ROOT" not in os.environ:
        pytest.exit(
            "run the tests through launch_scripts/test.sh (or `source launch_scripts/env.sh` first)",
            returncode=2,
        )


_require_env()
# Every rclpy process of the tests (the bridge, observers, clients) must announce itself
# every 250 ms, or one that was up first is learned by the others only after 3 s.
_profile = os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")
if not os.path.isfile(_profile):
    pytest.exit(f"FASTRTPS_DEFAULT_PROFILES_FILE={_profile!r} is not a file (env.sh sets it)", returncode=2)


@pytest.fixture(scope="session")
def domain_id() -> int:
    """A ROS_DOMAIN_ID of this test run's own (V2X_TEST_DOMAIN_ID, else from the pid)."""
    if "V2X_TEST_DOMAIN_ID" in os.environ:
        return int(os.environ["V2X_TEST_DOMAIN_ID"])
    return 20 + os.getpid() % 80


@pytest.fixture(scope="session")
def bin_dir() -> pathlib.Path:
    """Where the Rust executables are (V2X_BIN_DIR, default target/release)."""
    path = pathlib.Path(os.environ.get("V2X_BIN_DIR", ROOT / "target" / "release"))
    if not (path / "v2x-msgs-echo").exists():
        pytest.fail(f"no Rust binaries in {path}: run `cargo build --release --workspace` first")
    return path


@pytest.fixture(scope="session")
def ros_env(domain_id) -> dict:
    """The environment for child processes: this run's domain, Fast DDS for rclpy."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("V2X_LOG", "warn")
    return env


@pytest.fixture(scope="session")
def rclpy_context(domain_id):
    """An rclpy context on the private domain, shut down at the end of the session."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    context.try_shutdown()


def run(cmd, **kwargs) -> subprocess.CompletedProcess:
    """Runs a command to completion, raising with its stderr on failure."""
    kwargs.setdefault("capture_output", True)
    kwargs.setdefault("text", True)
    kwargs.setdefault("timeout", 60)
    result = subprocess.run(cmd, **kwargs)
    if result.returncode != 0:
        raise AssertionError(f"{cmd} failed ({result.returncode}): {result.stderr}")
    return result
