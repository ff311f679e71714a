<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of every participant of a run across hosts (rlt node, rlt run remote=..., the hosts'
  launch files and containers), set through FASTRTPS_DEFAULT_PROFILES_FILE with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET unless the environment names another profiles file.
  Transport: UDPv4 on every interface, and no shared memory: two containers on one host share /dev/shm
  only with ipc: host, and a participant that sees a peer's shared-memory locator it cannot open waits for
  it instead of using UDP. Discovery: Fast DDS' multicast (239.255.0.1) on the subnet, and the addresses of
  ROS_STATIC_PEERS (rmw_fastrtps adds them as initial peers) where multicast does not pass.
  heartbeatPeriod 50 ms and participant announcements every 0.25 s, as for a single host (fastdds_nodes.xml):
  a sample lost on a lossy link is repaired within 50 ms.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rlt_hosts_udpv4</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rlt_hosts_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
      <userTransports>
        <transport_id>rlt_hosts_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="rlt_hosts_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
