"""The environment of a test run: ROS traffic on this machine, on a domain of the run's own,
with our Fast DDS profile; small BLAS."""

from __future__ import annotations

import os
from collections.abc import MutableMapping

# Domain ids of test runs: FIRST_TEST_DOMAIN + pid % TEST_DOMAINS (Fast DDS's ports for
# domains up to 232 stay below 65535; the tests' stay below the bench's, bench/transport.py).
FIRST_TEST_DOMAIN = 20
TEST_DOMAINS = 180


def isolate_ros(environ: MutableMapping[str, str] = os.environ) -> None:
    """Before rclpy makes its first participant: no traffic off the machine
    (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), a domain of this process's own (ROS_DOMAIN_ID),
    config/dds_profile.xml, one BLAS thread. What the caller set already is kept."""
    environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    environ.setdefault('ROS_DOMAIN_ID', str(FIRST_TEST_DOMAIN + os.getpid() % TEST_DOMAINS))
    # Small matrix products on a shared machine: threaded BLAS only adds stalls.
    environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    from ar601m_grasp.ros.spin import use_dds_profile  # rclpy only when used

    use_dds_profile(environ)
