<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of rlt's own participants (its monitor, rlt stop, the tests' probes), set through
  FASTRTPS_DEFAULT_PROFILES_FILE with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (so that rmw_fastrtps leaves the
  transports to this file) unless the environment names another profiles file. The nodes use
  fastdds_nodes.xml.

  Transport: UDPv4 on the loopback interface only, discovery by unicast to this host's participants (as ROS
  2's LOCALHOST range does, and it talks to participants of that range). Nothing leaves the host, and
  nothing goes through shared memory: when rlt itself is killed (SIGKILL) it leaves no segments in /dev/shm
  (its nodes, told of its death, end cleanly and remove theirs).

  heartbeatPeriod: 50 ms, as for the nodes (see fastdds_nodes.xml); participant announcements every 0.25 s, as
  for the nodes.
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
        <discovery_config>
          <!-- a participant re-announces itself every 0.25 s (default 3 s): one that starts while another's
               initial announcements are under way is found within a quarter of a second, not up to 3 s later -->
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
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
