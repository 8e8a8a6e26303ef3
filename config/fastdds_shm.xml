<?xml version="1.0" encoding="UTF-8" ?>
<!--
  suture_perception: Fast DDS 3.x profile for one machine, shared memory only.

  Selected by suture_perception.ros_env (FASTDDS_DEFAULT_PROFILES_FILE). The participant
  profile is the default one, so every rmw_fastrtps_cpp participant of the process uses it.
  The builtin transports (UDPv4 + a 512 KiB SHM segment) are replaced by one SHM transport
  whose segment holds a left + right 1536x1024 bgr8 pair (2 x 4.7 MB) several times over,
  so camera frames are never dropped for lack of segment space. With no UDP transport
  the participants can only see peers on this host: discovery (PDP/EDP) runs over SHM too.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>suture_shm</transport_id>
        <type>SHM</type>
        <!-- 64 MiB: room for ~13 full-size bgr8 images in flight per participant -->
        <segment_size>67108864</segment_size>
        <port_queue_capacity>512</port_queue_capacity>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="suture_perception_shm_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>suture_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <!-- Writers announce a heartbeat every 100 ms (Fast DDS default: 3 s), so reliable
         readers acknowledge and repair within ~0.1 s instead of seconds, and a
         reliable writer (bag replay) can flush its last samples before it is destroyed. -->
    <data_writer profile_name="suture_perception_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
