<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for the node graph's large messages (640x480 RGB-D frames are ~2 MB).
  Fast DDS's built-in shared-memory transport has 0.5 MB segments; a larger sample falls back
  to UDP fragments, and on localhost best-effort images are then mostly lost (measured with
  bench/bench_recorder.py: 30-45 % of 640x480 Images arrived at 30 Hz). With a 16 MB segment
  per participant every sample arrived. Use it for every process of the graph (the
  publisher's segment is the one that matters):
      export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/essg_bringup/config/fastdds_large_data.xml

  Discovery: Fast DDS announces a new participant 5 times in its first 0.5 s, then every 3 s. The
  graph's processes start over 2-3 s on 2 busy cores, so a participant that came up after another's
  first announcements often found it only at the next one: the demo's recorder saw sim_bridge's
  topics 3.0-3.6 s after sim_bridge was up, in 3 of 3 starts (bench/bench_demo.py, nodes.log). With 10
  announcements in the first 2 s and one every second after, 0.0-0.6 s in 3 of 3. The lease (how
  long a silent participant is kept) is 10 s instead of 20 s, still ten announcements.

  Services: a server that receives a request before it has matched the client's reply reader waits
  for that match up to its reply writer's max_blocking_time (rmw_fastrtps's rmw_send_response), 100 ms
  by default, and then drops the response ("failed to send response (timeout): client will not
  receive response"). On 2 busy cores a new client's reply reader was matched later than that: a
  CI run's /recorder/stats call never got its answer. "service" is the profile rmw_fastrtps gives
  every service's reply writer; 1 s there is waited only in that race and ends at the match.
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
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>10</count>
            <period><nanosec>200000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          <leaseDuration><sec>10</sec></leaseDuration>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="service">
    <qos>
      <reliability>
        <max_blocking_time><sec>1</sec></max_blocking_time>
      </reliability>
    </qos>
  </data_writer>
</profiles>
