<?xml version="1.0" encoding="UTF-8" ?>
<!-- dz_servo's Fast DDS profile for the realtime executables (see dz_plant/ros/dds_profile.py).

     One setting: every DataWriter sends a HEARTBEAT every 10 ms while it holds unacknowledged
     samples (Fast DDS's default is 3 s, with piggybacked heartbeats in between). A reliable
     reader (the recorder) acknowledges only in answer to a heartbeat, and a volatile writer
     drops each acknowledged sample from a history it searches linearly: acknowledgements of
     hundreds of samples at a time held the controller's and the plant's DDS receive threads,
     above the 2 kHz tick, for 0.8-1.9 ms, several times a second (ftrace and perf, 2026-12-16:
     4.9-6.0 such runs per second; with this profile none over 0.3 ms). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="dz_servo_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
