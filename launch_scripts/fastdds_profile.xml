<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS (rclpy, rmw_fastrtps_cpp) settings for the v2x graph, loaded by env.sh through
     FASTRTPS_DEFAULT_PROFILES_FILE. A reliable writer sends the samples a late-joining
     reader missed (the transient-local map and states) after its next heartbeat: 3 s by
     default, which would hold the lock-step episode that long at step 0. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <publisher profile_name="v2x_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </publisher>
  </profiles>
</dds>
