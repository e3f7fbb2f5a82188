"""Print pins for every distribution pip installed into the running environment.

`pip freeze` also lists the `*.egg-info` directories that the ROS 2 wheels carry inside
them (rclpy, std_msgs, ...). Those are not PyPI distributions, and pinning them would make
pip look for packages that do not exist, so only `*.dist-info` installed by pip count here.
"""

import importlib.metadata
import sys


def pins() -> list[str]:
    found = {}
    for dist in importlib.metadata.distributions():
        path = getattr(dist, "_path", None)
        if path is None or not str(path).endswith(".dist-info"):
            continue
        installer = (dist.read_text("INSTALLER") or "").strip()
        name = dist.metadata["Name"]
        if installer != "pip" or name.lower() == "pip":
            continue
        found[name.lower()] = f"{name}=={dist.version}"
    return [found[key] for key in sorted(found)]


if __name__ == "__main__":
    sys.stdout.write("".join(line + "\n" for line in pins()))
