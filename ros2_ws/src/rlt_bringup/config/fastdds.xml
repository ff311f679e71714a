<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of the processes of an rlt run. rlt sets FASTRTPS_DEFAULT_PROFILES_FILE to this file (and
  ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, so that rmw_fastrtps leaves the transports to this file) unless the
  environment names another profiles file. ROS 2 QoS (reliability, durability, history) still comes from the
  nodes; this only sets what ROS 2 does not.

  Transport: UDPv4 on the loopback interface only, discovery by unicast to this host's participants (as ROS
  2's LOCALHOST range does). Nothing leaves the host, and nothing goes through shared memory: a participant
  killed by SIGKILL leaves no segments in /dev/shm for later participants to stumble on (with LOCALHOST,
  rmw_fastrtps adds Fast DDS' shared-memory transport). Measured here: no slower for this graph's traffic
  than shared memory. A user's `ros2` tools with the default LOCALHOST range see the graph.

  heartbeatPeriod: how often a reliable writer asks its readers which samples they lack. Fast DDS' default
  (3 s) made every node's last publications wait 1.6-2.3 s for their acknowledgements before the node could
  announce its counts and exit; at 50 ms they are acknowledged in 0.05 s, and a sample lost on the wire is
  repaired in 50 ms instead of seconds.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rlt_loopback_udpv4</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- initial peers are tried at the ports of participant ids 0..31 of the domain (a run has 5-6) -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rlt_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <!-- discovery by unicast to this host's participants, as ROS 2's LOCALHOST range does: no multicast -->
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>rlt_loopback_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="rlt_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
