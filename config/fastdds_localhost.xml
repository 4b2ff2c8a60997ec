<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for the drill_rig node suite on one host (drill_rig/transport/fastdds.py
  sets FASTDDS_DEFAULT_PROFILES_FILE to this file for the nodes drill_rig starts and for a
  plant in simulated time, unless the user has set a profile file; otherwise, with
  `ros2 run`, it is opt-in:
      export FASTDDS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix drill_rig)/share/drill_rig/config/fastdds_localhost.xml

  * Shared memory with room for bursts: in unpaced simulated time the plant publishes
    5-7 k samples per second and topic, and a subscriber descheduled for tens of ms
    filled the default port queue (512 messages) and segment (512 KiB); a full port drops
    the datagram and the writer resends it after the reader's NACK (the plant's dds.asyn
    thread, bench/bench_ros_throughput.py - -threads). UDPv4 stays for other hosts'
    discovery and data (the node suite itself runs with ROS_AUTOMATIC_DISCOVERY_RANGE).
  * Writers beat every 5 ms instead of 3 s: a writer learns that a reader has a sample
    from the reader's answer to a heartbeat, and the plant waits for its subscribers'
    acknowledgements in unpaced simulated time.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>drill_rig_shm</transport_id>
        <type>SHM</type>
        <segment_size>8388608</segment_size>
        <port_queue_capacity>8192</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>drill_rig_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="drill_rig_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>drill_rig_shm</transport_id>
          <transport_id>drill_rig_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="drill_rig_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>5000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
