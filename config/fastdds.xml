<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for arm_motion's nodes. arm_ros.transport points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user set a profiles file or another RMW,
  or chose other interfaces with ARM_MOTION_DDS_INTERFACES (then it writes a copy of this
  file with those addresses in the whitelist, or without the participant profile for "all").

  Loopback by construction: every participant uses only the transports below, never Fast
  DDS's builtin ones (UDPv4 on every interface). UDPv4 is bound to 127.0.0.1 alone, so no
  socket of a node listens on a network another host can reach; shared memory carries the
  data between local processes as the builtin transports would (Fast DDS 2.14 adds SHM only
  with the builtin transports, so it is named here).
  Measured: every UDP socket of a node on 127.0.0.1, and a node on a second host (a network
  namespace, test/security) neither discovers nor reaches the suite.

  A reliable writer learns that its readers have everything only from their
  acknowledgements, and an idle reader acknowledges only when the writer sends a
  heartbeat: Fast DDS's default period of 3 s made every run end with the
  simulator's wait for the recorder's acknowledgements timing out (1 s). A 50 ms
  period ends that wait in tens of milliseconds, for 20 small messages a second.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>arm_motion_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>arm_motion_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="arm_motion_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>arm_motion_shm</transport_id>
        <transport_id>arm_motion_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="arm_motion_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
