"""Private network namespaces for multi-process LCM runs.

LCM's udpm transport joins a multicast group on the default interface; with
ttl=0 nothing leaves the host, but a private namespace (``unshare -n``) with
only ``lo`` makes that certain: the processes can reach nothing but each
other. :func:`reexec_in_private_netns` re-runs a command inside one, after
``ip link set lo up``, enabling multicast on lo and routing 224.0.0.0/4 to
it.
"""

import os
import shutil
import socket
import subprocess
import sys

SETUP = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"
MARKER = "SSM_PRIVATE_NETNS"


def interfaces() -> list[str]:
    """The network interfaces of this process's namespace.

    (Not /sys/class/net: sysfs shows the namespace it was mounted in.)
    """
    try:
        return sorted(name for _, name in socket.if_nameindex())
    except OSError:
        return []


def in_private_netns() -> bool:
    """True when lo is the only interface (and it was set up by us or the caller)."""
    return interfaces() == ["lo"]


def unshare_available(timeout: float = 10.0) -> tuple[bool, str]:
    """Whether `unshare -n` works here, and if not, why (for a precise skip)."""
    if shutil.which("unshare") is None:
        return False, "the unshare command is not installed"
    if shutil.which("ip") is None:
        return False, "the ip command (iproute2) is not installed"
    try:
        result = subprocess.run(
            ["unshare", "-n", "sh", "-c", SETUP],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as error:
        return False, f"unshare -n failed: {error}"
    if result.returncode != 0:
        return False, f"unshare -n failed: {result.stderr.strip() or result.returncode}"
    return True, ""


def private_netns_command(argv: list[str]) -> list[str]:
    """argv wrapped to run in a fresh namespace with multicast on lo."""
    return ["unshare", "-n", "sh", "-c", f'{SETUP} && exec "$@"', "sh", *argv]


def reexec_in_private_netns(argv: list[str] | None = None) -> int:
    """Runs this Python program again inside a private namespace; returns its exit code."""
    argv = [sys.executable, *(sys.argv if argv is None else argv)]
    env = dict(os.environ, **{MARKER: "1"})
    return subprocess.call(private_netns_command(argv), env=env)


def child_environment(lcm_url: str) -> dict:
    """The environment for processes that use LCM inside the namespace."""
    env = dict(os.environ)
    allowed = env.get("DRAKE_ALLOW_NETWORK")
    if allowed is not None and allowed != "none" and "lcm" not in allowed.split(":"):
        env["DRAKE_ALLOW_NETWORK"] = f"{allowed}:lcm"
    elif allowed == "none":
        env["DRAKE_ALLOW_NETWORK"] = "lcm"
    env["LCM_DEFAULT_URL"] = lcm_url
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env
