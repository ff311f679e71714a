<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of the node processes of an rlt run (rlt sets FASTRTPS_DEFAULT_PROFILES_FILE to this file
  unless the environment names another). With ROS 2's LOCALHOST range rmw_fastrtps gives the nodes shared
  memory and loopback UDP: the setpoint and measurement streams between the restart and actuator nodes and
  the recorder go through shared memory (measured here on the full paper case: 26 s of graph without the
  recorder, against 43 s over loopback UDP alone). rlt removes what a killed node leaves in /dev/shm.

  heartbeatPeriod: how often a reliable writer asks its readers which samples they lack. Fast DDS' default
  (3 s) made every node's last publications wait 1.6-2.3 s for their acknowledgements before the node could
  announce its counts and exit; at 50 ms they are acknowledged in 0.05 s, and a sample lost on the wire is
  repaired in 50 ms instead of seconds.

  Participant announcements: every 0.25 s (Fast DDS' default is 3 s), and 10 initial ones 0.1 s apart. In
  about half the runs the nodes and rlt's monitor found each other 2-3 s late (a participant that came up
  while another's initial announcements were under way waited for the next periodic one); with these, a
  2-s run is released 2.5-3.5 s after its start instead of 4.6-5.2 s. The transports stay rmw_fastrtps'.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="rlt_node_participant" is_default_profile="true">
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
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="rlt_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
