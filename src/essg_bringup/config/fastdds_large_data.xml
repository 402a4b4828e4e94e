<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for the node graph's large messages (640x480 RGB-D frames are ~2 MB).
  Fast DDS's built-in shared-memory transport has 0.5 MB segments; a larger sample falls back
  to UDP fragments, and on localhost best-effort images are then mostly lost (measured with
  bench/bench_recorder.py: 30-45 % of 640x480 Images arrived at 30 Hz). With a 16 MB segment
  per participant every sample arrived. Use it for every process of the graph (the
  publisher's segment is the one that matters):
      export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/essg_bringup/config/fastdds_large_data.xml
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <maxMessageSize>4194304</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_large</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="essg_large_data" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp_large</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
