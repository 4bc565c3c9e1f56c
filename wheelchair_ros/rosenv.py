"""The environment every ROS process of the project runs with.

DDS discovery stays on this machine unless a project setting (the ``--dds-discovery`` option of
every command and node) says otherwise: the inherited ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is
overridden, never trusted, because Fast DDS's default sends multicast out of the network interface.
The shipped Fast DDS profiles shorten initial discovery; for the ranges ``localhost`` and ``off``
(``data/fastdds_profile.xml``) they also bind every receiving UDP socket to 127.0.0.1, for
``subnet`` and ``system_default`` (``data/fastdds_profile_subnet.xml``) Fast DDS keeps every
interface. A profile the user names in ``FASTDDS_DEFAULT_PROFILES_FILE`` is kept.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from importlib import resources

DISCOVERY_RANGES = ("localhost", "subnet", "system_default", "off")
DEFAULT_DISCOVERY_RANGE = "localhost"
DISCOVERY_OPTION = "--dds-discovery"
PRIVATE_DOMAIN_IDS = range(1, 102)     # Fast DDS refuses higher ids ("Calculated port number is too high")


def reserve_private_domain_id():
    """(domain id, lock file) of a private ROS domain in 1-101 that no other run on this machine holds.

    Each id is held by an exclusive lock on ``<tmp>/wheelchair_ros_domain_<id>.lock`` for as long as
    the returned file stays open, so parallel test runs and benchmarks never see each other.
    """
    import fcntl
    import random
    import tempfile

    ids = list(PRIVATE_DOMAIN_IDS)
    random.shuffle(ids)
    for domain in ids:
        fh = open(os.path.join(tempfile.gettempdir(), f"wheelchair_ros_domain_{domain}.lock"), "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        return domain, fh
    raise RuntimeError("all ROS domain ids 1-101 are held by other runs on this machine")


PROFILE_FILES = {"localhost": "fastdds_profile.xml", "off": "fastdds_profile.xml",
                 "subnet": "fastdds_profile_subnet.xml", "system_default": "fastdds_profile_subnet.xml"}


def fastdds_profile(discovery_range: str = DEFAULT_DISCOVERY_RANGE) -> str:
    """Path of the shipped Fast DDS XML profile for ``discovery_range`` (loopback-only unless subnet)."""
    return str(resources.files("wheelchair_ros") / "data" / PROFILE_FILES[discovery_range])


def _shipped_profiles() -> set[str]:
    return {fastdds_profile(r) for r in PROFILE_FILES}


def ros_environment(base: Mapping[str, str] | None = None, *,
                    discovery_range: str = DEFAULT_DISCOVERY_RANGE,
                    domain_id: int | None = None,
                    log_dir: str | None = None) -> dict[str, str]:
    """Return ``base`` (default: ``os.environ``) with what the project's ROS processes need.

    ``discovery_range`` is one of ``DISCOVERY_RANGES``; it always replaces an inherited
    ``ROS_AUTOMATIC_DISCOVERY_RANGE``. ``domain_id`` (1-101 for private test domains) and
    ``log_dir`` (``ROS_LOG_DIR``) are set when given.
    """
    if discovery_range not in DISCOVERY_RANGES:
        raise ValueError(f"discovery range {discovery_range!r} is not one of {', '.join(DISCOVERY_RANGES)}")
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range.upper()
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if env.get("FASTDDS_DEFAULT_PROFILES_FILE", "") in {"", *_shipped_profiles()}:   # never the user's own
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = fastdds_profile(discovery_range)
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *prefixes])
    if domain_id is not None:
        if not 0 <= domain_id <= 232:
            raise ValueError(f"ROS domain id {domain_id} is outside 0-232")
        env["ROS_DOMAIN_ID"] = str(domain_id)
    if log_dir is not None:
        env["ROS_LOG_DIR"] = log_dir
    return env


def apply(discovery_range: str = DEFAULT_DISCOVERY_RANGE, **kwargs) -> None:
    """Set up this process's own environment; call before ``rclpy.init``."""
    os.environ.update(ros_environment(discovery_range=discovery_range, **kwargs))


def split_option(argv: list[str], option: str, choices, default: str,
                 normalise=lambda value: value) -> tuple[str, list[str]]:
    """Take ``OPTION VALUE`` (or ``OPTION=VALUE``) out of ``argv``: the value (``default`` when
    absent; ValueError unless one of ``choices``) and the remaining arguments."""
    rest, value = [], default
    it = iter(argv)
    for arg in it:
        if arg == option:
            value = next(it, None)
            if value is None:
                raise ValueError(f"{option} needs a value: one of {', '.join(choices)}")
        elif arg.startswith(option + "="):
            value = arg.split("=", 1)[1]
        else:
            rest.append(arg)
    value = normalise(value)
    if value not in choices:
        raise ValueError(f"{option} {value!r}: choose one of {', '.join(choices)}")
    return value, rest


def split_discovery_option(argv: list[str]) -> tuple[str, list[str]]:
    """Take ``--dds-discovery RANGE`` (or ``--dds-discovery=RANGE``) out of ``argv``.

    Returns the range (the default when absent) and the remaining arguments, so node entry points
    can strip it before handing the rest to rclpy.
    """
    return split_option(argv, DISCOVERY_OPTION, DISCOVERY_RANGES, DEFAULT_DISCOVERY_RANGE, str.lower)
