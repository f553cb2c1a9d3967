"""Commands that speak DDS, kept off the machine's network: inside a private network namespace (loopback
with multicast) where the machine allows one, else with discovery limited to localhost; a random domain."""

from __future__ import annotations

import os
import random
import shutil
import subprocess
from functools import cache

SETUP = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && "


@cache
def private_network() -> bool:
    return shutil.which("unshare") is not None and shutil.which("ip") is not None and subprocess.run(
        ["unshare", "-rn", "sh", "-c", SETUP + "true"], check=False, capture_output=True).returncode == 0


def isolated(command: list[str]) -> tuple[list[str], dict[str, str]]:
    """``command`` wrapped to run isolated, and its environment."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 100)), RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if not private_network():
        return command, env
    return ["unshare", "-rn", "sh", "-c", SETUP + " ".join(f"'{a}'" for a in command)], env
