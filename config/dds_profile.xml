<?xml version="1.0" encoding="UTF-8"?>
<!-- The Fast DDS profile of every participant ar601m_grasp starts: node processes (ros/spin.py:
     run_node), the in-process graph and the demo (ros/graph.py), the test kit
     (ar601m_grasp.testing) and the launch file set it as the default profile unless one of the
     user's own is set (FASTDDS_DEFAULT_PROFILES_FILE). Fast DDS 3.x (Kilted's rmw_fastrtps 9.x);
     the XML also parses in 2.x (Jazzy). See docs/transport.md.

     Liveness (issue 18): the default lease is 20 s, so a killed node's services still looked
     ready for 20 s, callers waited out their whole timeouts and a restarted server's first
     request went to the dead one. With a lease of 1 s announced every 0.2 s a killed server
     leaves the graph within about 1 s (0.94 s measured), which ros/service_calls.py watches for.

     Transport (issue 14): one 640 x 480 cloud is 3.7 MB as x, y, z float32 (point_step 12),
     4.9 MB as XYZRGB (16) and 9.8 MB in PCL's padded XYZRGB (32). Samples travel in fragments
     of the smallest maxMessageSize of the transports (UDPv4's 64 kB), and every fragment in
     flight holds a buffer of the sender's shared-memory segment until the readers have taken
     it. Fast DDS's default segment is 512 kB: a 3.7 MB best-effort cloud cannot be in it at
     once, fragments are dropped and the cloud is lost (0 of 24 arrived, issue 14); a reliable
     one is repaired fragment by fragment (about 40 ms). The segment here holds 8 XYZ clouds or
     3 padded XYZRGB ones, and the port queue (descriptors waiting at a reader) the fragments
     of 16 XYZ clouds. The segment is mapped per process; pages are used only as they are
     touched (in Docker, give /dev/shm room with docker run's shm-size option).
     Data sharing (zero copy) is not possible for PointCloud2: Fast DDS offers it only for
     bounded (plain) types.
     The builtin transports stay (Fast DDS's default SHM and UDPv4, for other hosts and for
     tools that do not share memory with us); under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
     rmw_fastrtps puts its own SHM and localhost UDPv4 in their place. Ours is added to
     them. Turning the builtins off and naming a UDPv4 of our own instead made two UDPv4
     transports under LOCALHOST, and a restarted node's first exchanges were lost (3 of 9
     runs of test/test_kill_restart.py failed, 0 of 6 so; docs/transport.md). -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ar601m_grasp_shm</transport_id>
        <type>SHM</type>
        <segment_size>33554432</segment_size>
        <port_queue_capacity>1024</port_queue_capacity>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ar601m_grasp" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>1</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>ar601m_grasp_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>true</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
