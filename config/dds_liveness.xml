<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile of every node process (ros/spin.py: run_node sets it as the
     default profile unless one is set already). The default lease is 20 s: a killed node's
     services still looked ready for 20 s, so callers waited out their whole timeouts and a
     restarted server's first request went to the dead one (issue 18). With a lease of 1 s
     announced every 0.2 s a killed server leaves the graph within about 1 s (0.94 s
     measured here), which ros/service_calls.py watches for. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="ar601m_grasp_liveness" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>1</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
