"""Cloud QoS and transport (issue 14, item 3), between processes.

(a) The handle_detector's default subscription (best effort, ros/qos.py) receives clouds from
a best-effort publisher (a camera driver's sensor-data QoS) and from a reliable one (the
sim's), each in its own process; with ``cloud_reliable`` it receives the reliable one only.
(b) config/dds_profile.xml is in effect in a node process: a full 640 x 480 cloud (3.7 MB)
published best effort reaches the handle_detector running as its own process, whose Fast DDS
participant maps the profile's shared-memory segment. The segment is what tells the profile
apart: with Fast DDS's default transport one frame of a few still gets through at this 5 Hz
(checked by hand), while at 30 Hz most are lost (bench/transport.py measures both).

The detector tells which publisher its latest cloud came from by the cloud's stamp, which
it copies into the DetectHandles answer: each publisher stamps its clouds with its own tag.
"""

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('ar601m_grasp_interfaces')

from ar601m_grasp_interfaces.srv import DetectHandles  # noqa: E402

from ar601m_grasp.ros.graph import NODES, node_arguments  # noqa: E402
from ar601m_grasp.ros.service_calls import call_service  # noqa: E402
from ar601m_grasp.ros.spin import dds_profile_path  # noqa: E402
from ar601m_grasp.testing import GraphOptions, start_graph  # noqa: E402

pytestmark = pytest.mark.slow
PUBLISHER = Path(__file__).resolve().parent / 'cloud_publisher.py'
REPO = Path(__file__).resolve().parent.parent
BEST_EFFORT_TAG, RELIABLE_TAG, FULL_FRAME_TAG = 11, 22, 33
RECEIVE_WITHIN = 30.0  # each publisher's cloud at the detector [s]
NOT_RECEIVED_FOR = 3.0  # the reliable-only detector never sees the best-effort cloud in [s]
ANSWER_TIMEOUT = 10.0  # one DetectHandles answer [s]
POLL = 0.1  # [s]
# The detector only answers what it was given: the tests ask it, it detects nothing itself.
DETECTOR = {'handle_detector': {'detect_on_receive': False}}


def start_publisher(reliability: str, tag: int, *extra: str) -> subprocess.Popen:
    """A cloud publisher in its own process (test/cloud_publisher.py), ready once matched."""
    environ = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    return subprocess.Popen([sys.executable, str(PUBLISHER), '--reliability', reliability,
                             '--tag', str(tag), *extra], env=environ, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def stop(process: subprocess.Popen) -> str:
    """End a publisher; its output."""
    process.terminate()
    output, _ = process.communicate(timeout=10.0)
    return output


def latest_tags(node, service: str, wanted: set[int], within: float) -> set[int]:
    """The tags of the clouds the detector behind ``service`` held while asked for up to
    ``within`` [s], stopping once ``wanted`` are all seen."""
    client = node.create_client(DetectHandles, service)
    seen: set[int] = set()
    deadline = time.monotonic() + within
    try:
        while time.monotonic() < deadline and not wanted <= seen:
            answer = call_service(node, client, DetectHandles.Request(use_latest=True),
                                  timeout=ANSWER_TIMEOUT)
            if answer.success:
                seen.add(answer.handles.header.stamp.sec)
            time.sleep(POLL)
    finally:
        node.destroy_client(client)
    return seen


def test_the_detector_takes_best_effort_and_reliable_publishers_in_other_processes():
    from ar601m_grasp.ros.handle_detector_node import HandleDetectorNode

    with start_graph(GraphOptions(nodes=('handle_detector',), parameters=DETECTOR)) as graph:
        # A second detector, reliable only, beside the default one, on the same topic.
        spec = next(spec for spec in NODES if spec.name == 'handle_detector')
        strict = HandleDetectorNode(context=graph.context, cli_args=node_arguments(
            spec, {'handle_detector': {'detect_on_receive': False, 'cloud_reliable': True,
                                       'cloud_topic': '/camera/depth/points'}},
            namespace='reliable_only'))
        graph.in_process.add_node(strict)
        publishers = [start_publisher('best_effort', BEST_EFFORT_TAG),
                      start_publisher('reliable', RELIABLE_TAG)]
        try:
            for publisher in publishers:
                assert publisher.stdout.readline().strip() == 'ready', stop(publisher)
            both = {BEST_EFFORT_TAG, RELIABLE_TAG}
            assert latest_tags(graph.node, 'detect_handles', both, RECEIVE_WITHIN) == both
            # Reliable only: the reliable publisher's clouds arrive, the best-effort ones
            # never match.
            assert latest_tags(graph.node, '/reliable_only/detect_handles', {RELIABLE_TAG},
                               RECEIVE_WITHIN) == {RELIABLE_TAG}
            assert latest_tags(graph.node, '/reliable_only/detect_handles', both,
                               NOT_RECEIVED_FOR) == {RELIABLE_TAG}
        finally:
            for publisher in publishers:
                stop(publisher)


def shared_memory_segments(pid: int) -> dict[str, int]:
    """The Fast DDS shared-memory segments process ``pid`` maps: {path: mapped bytes}."""
    segments: dict[str, int] = {}
    for line in Path(f'/proc/{pid}/maps').read_text().splitlines():
        fields = line.split()
        if len(fields) >= 6 and re.fullmatch(r'/dev/shm/fastdds_[0-9a-f]+', fields[5]):
            start, end = (int(value, 16) for value in fields[0].split('-'))
            segments[fields[5]] = segments.get(fields[5], 0) + end - start
    return segments


def test_the_profile_carries_a_full_best_effort_frame_to_a_node_process():
    segment_size = int(re.search(r'<segment_size>(\d+)</segment_size>',
                                 dds_profile_path().read_text()).group(1))
    options = GraphOptions(mode='processes', nodes=('handle_detector',), parameters=DETECTOR)
    with start_graph(options) as graph:
        publisher = start_publisher('best_effort', FULL_FRAME_TAG, '--height', '480',
                                    '--width', '640')
        try:
            assert publisher.stdout.readline().strip() == 'ready', stop(publisher)
            assert latest_tags(graph.node, 'detect_handles', {FULL_FRAME_TAG},
                               RECEIVE_WITHIN) == {FULL_FRAME_TAG}
        finally:
            stop(publisher)
        # The node process's participant has the profile's segment (besides, under
        # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps's own 512 kB one).
        sizes = shared_memory_segments(graph.processes['handle_detector'].pid).values()
        assert any(size >= segment_size for size in sizes), sorted(sizes)
