"""QoS of the point-cloud subscriptions we ship (the handle_detector's, and any other).

Camera drivers publish clouds best effort (sensor-data QoS); the sim publishes them reliably.
A best-effort reader matches both: DDS matches a writer and a reader when the writer offers
at least the reliability the reader requests, and best effort is the least (measured in
test/test_cloud_qos.py: a best-effort and a reliable publisher, each in its own process,
both reach the detector). A reliable reader matches only reliable writers. What the reader
gives up is repair: a reliable writer sends to a best-effort reader without resending what
was lost, so a large cloud crosses the network only whole or not at all; between processes
of one host the shared-memory transport of config/dds_profile.xml loses none (see
docs/transport.md). Reliable only (``reliable=True``) is for a reliable publisher on
another host over a lossy link.
"""

from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

# The newest cloud only: a detection slower than the camera skips clouds instead of working
# through stale ones.
CLOUD_DEPTH = 1


def cloud_subscription_qos(*, reliable: bool = False) -> QoSProfile:
    """The QoS of a cloud subscription: keep the newest, volatile; best effort (matches
    best-effort and reliable publishers) unless ``reliable`` (matches reliable ones only)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=CLOUD_DEPTH,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=qos_profile_sensor_data.durability)
