<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for arm_motion's nodes (arm_ros.nodeutil.init points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user already set a profiles file).

  A reliable writer learns that its readers have everything only from their
  acknowledgements, and an idle reader acknowledges only when the writer sends a
  heartbeat: Fast DDS's default period of 3 s made every run end with the
  simulator's wait for the recorder's acknowledgements timing out (1 s). A 50 ms
  period ends that wait in tens of milliseconds, for 20 small messages a second.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="arm_motion_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
