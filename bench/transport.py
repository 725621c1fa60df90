"""Benchmark of large point clouds between two processes: latency and messages lost.

A publisher process sends PointCloud2 clouds (x, y, z float32, ``--points`` points, as
conversions.cloud_to_msg builds them) at ``--rate`` for ``--seconds``; a subscriber process
records when each arrives. Latency is the wall time from just before ``publish()`` to the
start of the subscriber's callback (serialisation, transport, deserialisation and the
executor's wake-up: what a node sees); both processes read the same clock (one machine).
A message is lost when it never reaches the callback: lost on the way (the middleware's
message_lost event counts those it noticed: fragments missing from a best-effort sample) or
replaced in the reader's KEEP_LAST history by a newer one before the callback took it (a
subscriber slower than the rate, e.g. on a loaded machine). Each combination of transport
(Fast DDS's default, our profile config/dds_profile.xml) and reliability (best effort, as
camera drivers publish; reliable, as the sim publishes) runs as a fresh pair of processes
on a domain of its own; the QoS is the product's (KEEP_LAST, ``--depth`` 1 as the sim and
the handle_detector use). Prints a markdown table.

    AMENT_PREFIX_PATH=.venv .venv/bin/python bench/transport.py [--points 300000]
        [--rate 30] [--seconds 10] [--depth 1]

ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST unless set (as the Makefile and the tests run).
Timing on a shared machine is noisy: give the load (``uptime``) with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TOPIC = 'bench/points'
FRAME = 'camera_depth_optical_frame'
# Domain ids of the runs: one per run, away from the tests' (conftest: 20 + pid % 180 ...)
# only by chance, so each run also waits for its own peer before it counts.
DOMAIN_BASE = 200
DOMAIN_SPAN = 30
MATCH_WAIT = 20.0  # the publisher waits this long for the subscriber to match [s]
SETTLE = 1.0  # after matching, both sides' discovery finishes [s]
DRAIN = 2.0  # the subscriber listens this long after the last message was sent [s]
STOP_WAIT = 10.0  # a process ending after SIGINT [s]
PERCENTILE = 95
TRANSPORTS = ('default', 'profile')
RELIABILITIES = ('best_effort', 'reliable')


def _qos(reliability: str, depth: int):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy[reliability.upper()],
                      durability=DurabilityPolicy.VOLATILE)


def publish(args: argparse.Namespace) -> None:
    """The publisher process: wait for the subscriber, send, report what was sent."""
    import numpy as np
    import rclpy
    from sensor_msgs.msg import PointCloud2

    from ar601m_grasp.ros.conversions import cloud_to_msg

    rclpy.init()
    node = rclpy.create_node('transport_bench_publisher')
    publisher = node.create_publisher(PointCloud2, TOPIC, _qos(args.reliability, args.depth))
    points = np.random.default_rng(0).uniform(-1.0, 1.0, (args.points, 3))
    msg = cloud_to_msg(points, frame_id=FRAME, stamp=0.0)
    deadline = time.monotonic() + MATCH_WAIT
    while publisher.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            sys.exit(f'no subscriber matched within {MATCH_WAIT} s')
        time.sleep(0.05)
    time.sleep(SETTLE)
    count = int(round(args.rate * args.seconds))
    start = time.monotonic()
    for sequence in range(count):
        pause = start + sequence / args.rate - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        msg.header.frame_id = f'{FRAME}#{sequence}'
        now = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        publisher.publish(msg)
    Path(args.out).write_text(json.dumps({'sent': count, 'bytes': len(msg.data),
                                          'send_seconds': time.monotonic() - start}))
    time.sleep(DRAIN)  # a reliable writer repairs what the reader missed
    node.destroy_node()
    rclpy.try_shutdown()


def subscribe(args: argparse.Namespace) -> None:
    """The subscriber process: record each arrival until SIGINT, then write them."""
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from sensor_msgs.msg import PointCloud2

    arrivals: dict[int, float] = {}
    lost_in_transport = [0]  # what the middleware reports as lost (rmw message_lost)

    def on_lost(info) -> None:
        lost_in_transport[0] = info.total_count

    def on_cloud(msg: PointCloud2) -> None:
        received = time.time_ns()
        sent = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        arrivals[int(msg.header.frame_id.rsplit('#', 1)[1])] = (received - sent) * 1e-9

    rclpy.init()
    node = rclpy.create_node('transport_bench_subscriber')
    node.create_subscription(PointCloud2, TOPIC, on_cloud, _qos(args.reliability, args.depth),
                             event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    Path(args.out).write_text(json.dumps({'latencies': list(arrivals.values()),
                                          'lost_in_transport': lost_in_transport[0]}))
    node.destroy_node()
    rclpy.try_shutdown()


def child_environment(transport: str, domain: int) -> dict[str, str]:
    """The environment of a run's processes: its domain, and our profile or none."""
    from ar601m_grasp.ros.spin import DDS_PROFILE_VARIABLES, use_dds_profile

    environ = {name: value for name, value in os.environ.items()
               if name not in DDS_PROFILE_VARIABLES}
    environ['ROS_DOMAIN_ID'] = str(domain)
    environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    environ['OPENBLAS_NUM_THREADS'] = '1'
    if transport == 'profile':
        use_dds_profile(environ)
    return environ


def run_pair(args: argparse.Namespace, transport: str, reliability: str,
             domain: int) -> dict:
    """One publisher and one subscriber process; their figures."""
    with tempfile.TemporaryDirectory() as folder:
        # cwd: an empty folder, so no DEFAULT_FASTDDS_PROFILES.xml is picked up by accident.
        environ = child_environment(transport, domain)
        common = [sys.executable, __file__, '--points', str(args.points), '--rate',
                  str(args.rate), '--seconds', str(args.seconds), '--depth', str(args.depth),
                  '--reliability', reliability]
        sub_out, pub_out = Path(folder, 'sub.json'), Path(folder, 'pub.json')
        subscriber = subprocess.Popen([*common, '--role', 'sub', '--out', str(sub_out)],
                                      env=environ, cwd=folder)
        publisher = subprocess.Popen([*common, '--role', 'pub', '--out', str(pub_out)],
                                     env=environ, cwd=folder)
        publisher.wait(timeout=MATCH_WAIT + SETTLE + args.seconds * 3 + DRAIN + STOP_WAIT)
        subscriber.send_signal(signal.SIGINT)
        subscriber.wait(timeout=STOP_WAIT)
        if publisher.returncode != 0 or not pub_out.exists() or not sub_out.exists():
            raise RuntimeError(f'{transport}/{reliability}: publisher exited '
                               f'{publisher.returncode}, subscriber {subscriber.returncode}')
        sent = json.loads(pub_out.read_text())
        received = json.loads(sub_out.read_text())
    latencies = sorted(received['latencies'])
    result = {'transport': transport, 'reliability': reliability, 'sent': sent['sent'],
              'received': len(latencies), 'lost': sent['sent'] - len(latencies),
              'lost_in_transport': received['lost_in_transport'],
              'megabytes': sent['bytes'] / 1e6}
    if latencies:
        result['median_ms'] = statistics.median(latencies) * 1e3
        index = min(len(latencies) - 1, int(round(PERCENTILE / 100 * (len(latencies) - 1))))
        result['p95_ms'] = latencies[index] * 1e3
    return result


def table(results: list[dict]) -> str:
    """The results as a markdown table."""
    lines = ['| transport | reliability | cloud [MB] | sent | lost | of which the middleware '
             'reported lost | median [ms] | p95 [ms] |',
             '|---|---|---:|---:|---:|---:|---:|---:|']
    for r in results:
        median = f"{r['median_ms']:.1f}" if 'median_ms' in r else '-'
        p95 = f"{r['p95_ms']:.1f}" if 'p95_ms' in r else '-'
        name = 'Fast DDS default' if r['transport'] == 'default' else 'config/dds_profile.xml'
        lines.append(f"| {name} | {r['reliability'].replace('_', ' ')} | "
                     f"{r['megabytes']:.2f} | {r['sent']} | {r['lost']} | "
                     f"{r['lost_in_transport']} | {median} | {p95} |")
    return '\n'.join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--points', type=int, default=300_000)
    parser.add_argument('--rate', type=float, default=30.0, help='[Hz]')
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--depth', type=int, default=1, help='KEEP_LAST depth of both sides')
    parser.add_argument('--transports', default=','.join(TRANSPORTS))
    parser.add_argument('--reliabilities', default=','.join(RELIABILITIES))
    parser.add_argument('--role', choices=('pub', 'sub'), help=argparse.SUPPRESS)
    parser.add_argument('--reliability', choices=RELIABILITIES, help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.points < 1 or args.rate <= 0 or args.seconds <= 0 or args.depth < 1:
        parser.error('--points and --depth must be >= 1, --rate and --seconds > 0')
    if args.role == 'pub':
        return publish(args)
    if args.role == 'sub':
        return subscribe(args)
    transports = args.transports.split(',')
    reliabilities = args.reliabilities.split(',')
    unknown = sorted(set(transports) - set(TRANSPORTS)) + sorted(
        set(reliabilities) - set(RELIABILITIES))
    if unknown:
        parser.error(f'unknown {unknown}; valid transports {TRANSPORTS}, reliabilities '
                     f'{RELIABILITIES}')
    results = []
    first = DOMAIN_BASE + os.getpid() % DOMAIN_SPAN
    for index, (transport, reliability) in enumerate(
            (t, r) for t in transports for r in reliabilities):
        results.append(run_pair(args, transport, reliability, first + index))
        print(json.dumps(results[-1]), flush=True)
    print(f'\n{args.points} points at {args.rate:g} Hz for {args.seconds:g} s, KEEP_LAST '
          f'{args.depth}, ROS_AUTOMATIC_DISCOVERY_RANGE='
          f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')}; load "
          f'{os.getloadavg()[0]:.1f} (1 min) on {os.cpu_count()} CPUs\n')
    print(table(results))


if __name__ == '__main__':
    main()
