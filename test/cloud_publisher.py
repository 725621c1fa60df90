"""A camera driver stand-in for the QoS and transport tests, run as its own process:

    python test/cloud_publisher.py --reliability best_effort --tag 7 [--height 480 --width 640]

publishes a PointCloud2 in camera_depth_optical_frame on camera/depth/points at --rate until
killed, stamped --tag seconds (so that a receiver can tell the publishers apart), with
best-effort or reliable QoS (KEEP_LAST 1, volatile: a driver's sensor-data QoS, or the
sim's). A handful of points are finite and the rest NaN: the detector answers at once (no
handle), while the message keeps the size of a full frame. Prints 'ready' once a subscriber
has matched.
"""

import argparse
import sys
import time

import numpy as np
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from ar601m_grasp.ros.conversions import cloud_to_msg

FINITE_POINTS = 200  # the rest are NaN
MATCH_WAIT = 60.0  # [s]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--reliability', choices=('best_effort', 'reliable'), required=True)
    parser.add_argument('--tag', type=int, required=True)
    parser.add_argument('--height', type=int, default=1)
    parser.add_argument('--width', type=int, default=FINITE_POINTS)
    parser.add_argument('--rate', type=float, default=5.0)
    parser.add_argument('--topic', default='camera/depth/points')
    args = parser.parse_args()
    points = np.full((args.height, args.width, 3), np.nan)
    finite = np.random.default_rng(args.tag).uniform(-1.0, 1.0, (FINITE_POINTS, 3))
    points.reshape(-1, 3)[:FINITE_POINTS] = finite[:args.height * args.width]
    msg = cloud_to_msg(points if args.height > 1 else points[0],
                       frame_id='camera_depth_optical_frame', stamp=float(args.tag))
    rclpy.init()
    node = rclpy.create_node(f'cloud_publisher_{args.tag}')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy[args.reliability.upper()],
                     durability=DurabilityPolicy.VOLATILE)
    publisher = node.create_publisher(PointCloud2, args.topic, qos)
    deadline = time.monotonic() + MATCH_WAIT
    while publisher.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            sys.exit(f'no subscriber on {args.topic} within {MATCH_WAIT} s')
        time.sleep(0.05)
    print('ready', flush=True)
    try:
        while True:
            publisher.publish(msg)
            time.sleep(1.0 / args.rate)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
