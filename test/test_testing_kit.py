"""The test kit (ar601m_grasp.testing) as a downstream package uses it: its grasp_graph
fixture under a namespace with ROS arguments, in this process and as processes, ready when it
returns; its options checked. (examples/downstream_test runs the whole graph through it.)

The graph here is two light nodes (hand_target, finger_solver), so that each mode takes
seconds; a ROS argument remaps the finger solver's service, which shows the arguments reach
every node in both modes.
"""

import pytest

pytest.importorskip('ar601m_grasp_interfaces')

from ar601m_grasp_interfaces.srv import SolveFingers  # noqa: E402

from ar601m_grasp.errors import InvalidInputError  # noqa: E402
from ar601m_grasp.ros.service_calls import call_service  # noqa: E402
from ar601m_grasp.testing import MODES, GraphOptions, RunningGraph  # noqa: E402

pytestmark = pytest.mark.slow
NAMESPACE = '/kit_test'
NODES = ('hand_target', 'finger_solver')
REMAP = ('-r', 'solve_fingers:=fingers')  # relative: it applies within the namespace
ANSWER_TIMEOUT = 20.0  # [s]


@pytest.mark.parametrize('graph_options', [
    GraphOptions(mode=mode, namespace=NAMESPACE.lstrip('/'), nodes=NODES, ros_args=REMAP)
    for mode in MODES], indirect=True, ids=MODES)
def test_the_graph_fixture_runs_under_a_namespace_with_ros_args(grasp_graph: RunningGraph):
    assert grasp_graph.namespace == NAMESPACE  # 'kit_test' made absolute
    assert grasp_graph.node.get_namespace() == NAMESPACE  # the client is in it too
    # Ready: both nodes show their own services, remapped, all under the namespace.
    assert grasp_graph.service_names() == [f'{NAMESPACE}/compute_hand_target',
                                           f'{NAMESPACE}/fingers']
    served = {name for name, _ in grasp_graph.node.get_service_names_and_types()}
    assert not {'/compute_hand_target', '/solve_fingers', '/fingers',
                f'{NAMESPACE}/solve_fingers'} & served
    if grasp_graph.options.mode == 'processes':
        assert set(grasp_graph.processes) == set(NODES)
        assert not grasp_graph.dead()
    else:
        assert [n.get_name() for n in grasp_graph.in_process.nodes[:2]] == list(NODES)
    # And it answers, through the relative name, from the client's namespace: an empty
    # request is a failure with its reason, not a hang.
    client = grasp_graph.node.create_client(SolveFingers, 'fingers')
    try:
        answer = call_service(grasp_graph.node, client, SolveFingers.Request(),
                              timeout=ANSWER_TIMEOUT)
    finally:
        grasp_graph.node.destroy_client(client)
    assert not answer.success and answer.message, answer


def test_graph_options_say_what_is_valid():
    assert GraphOptions(namespace='/').namespace == ''
    assert GraphOptions(ros_args=['--ros-args', '-r', 'a:=b']).ros_args == ('-r', 'a:=b')
    with pytest.raises(InvalidInputError, match=r"mode 'docker' is not one of \('in_process'"):
        GraphOptions(mode='docker')
    with pytest.raises(InvalidInputError, match="namespace 'robot-1' is not a ROS namespace"):
        GraphOptions(namespace='robot-1')
    with pytest.raises(InvalidInputError, match="unknown node.*'gazebo'"):
        GraphOptions(nodes=('gazebo',))
    with pytest.raises(InvalidInputError, match='parameters for unknown node'):
        GraphOptions(parameters={'gazebo': {}})
    with pytest.raises(InvalidInputError, match='startup must be > 0 s'):
        GraphOptions(startup=0.0)
