# Parameters of the state_publisher node (ROS 2 parameter file), mirroring
# ar601m_grasp.ros.state_publisher_node.StatePublisherNodeConfig; test_state_publisher checks
# that they load and match the defaults. Keyed '/**' so that they apply under any namespace
# and node name (each node is given its own file; see ros/graph.py).
/**:
  ros__parameters:
    # robot URDF published and used for FK (empty: the shipped AR-601M); read-only
    urdf_path: ''
    # JointState topic the transforms are computed from; read-only
    joint_states_topic: 'joint_states'
    # topic of the URDF text (std_msgs/String, transient local); read-only
    robot_description_topic: 'robot_description'
