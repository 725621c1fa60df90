"""Launch the ar601m_grasp nodes, one process each, with their parameter files.

    ros2 launch ar601m_grasp ar601m_grasp.launch.py [nodes:=sim,handle_detector,...]
        [namespace:=/robot1]

The node list comes from ar601m_grasp.ros.graph.NODES, the same list the in-process runner
(`ar601m-grasp run`) and the tests use, so the three cannot drift apart. Each node process
gets config/dds_profile.xml as its Fast DDS profile (its main() sets it, ros/spin.py) unless
FASTDDS_DEFAULT_PROFILES_FILE names one of your own (docs/transport.md).
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from ar601m_grasp.paths import config_path
from ar601m_grasp.ros.graph import NODES, check_namespace, select
from launch import LaunchDescription


def _nodes(context, *args, **kwargs):
    wanted = LaunchConfiguration('nodes').perform(context)
    namespace = check_namespace(LaunchConfiguration('namespace').perform(context))
    specs = select([n for n in wanted.split(',') if n]) if wanted else NODES
    return [Node(package='ar601m_grasp', executable=spec.name, name=spec.name, output='screen',
                 namespace=namespace, parameters=[str(config_path(spec.params_file))])
            for spec in specs]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('nodes', default_value='',
                              description='comma-separated node names (empty: all)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description="the nodes' namespace, e.g. /robot1 (empty: root)"),
        OpaqueFunction(function=_nodes),
    ])
