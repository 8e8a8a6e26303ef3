<?xml version="1.0" encoding="UTF-8" ?>
<!--
  suture_perception: Fast DDS 3.x profile for one machine.

  Selected by suture_perception.ros.ros_env (FASTDDS_DEFAULT_PROFILES_FILE) together with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. The participant profile is the default one, so
  every rmw_fastrtps_cpp participant of the process starts from it. Fast DDS's builtin
  transports are off; two user transports replace them, in this order:

  1. suture_shm - shared memory with a 64 MiB segment, room for a left + right 1536x1024
     bgr8 pair (2 x 4.7 MB) several times over, so camera frames are never dropped for
     lack of segment space. It is listed first: for a reader on this host Fast DDS picks
     the SHM locator and skips the UDP ones, so user data (the images) travels here.
  2. suture_udp_lo - UDPv4 restricted to the loopback interface. LOCALHOST makes the rmw
     add UDPv4 locators (127.0.0.1 initial peers, a UDPv4 metatraffic unicast locator
     with the "any" address, no multicast); this transport serves them, binds every
     listening socket to 127.0.0.1 and carries discovery (PDP/EDP) between processes.

  Known limit of rmw_fastrtps_cpp 9.3.3 (see ros/ros_env.py): under LOCALHOST the rmw also
  appends its own default SHM (512 KiB) and unrestricted UDPv4 transports after these.
  Their listening sockets lose to ours (the ports are already bound to 127.0.0.1), but
  the extra UDPv4 transport still opens two send-only sockets (0.0.0.0:ephemeral and one
  per non-loopback interface address). No XML setting removes them.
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
      <transport_descriptor>
        <transport_id>suture_udp_lo</transport_id>
        <type>UDPv4</type>
        <!-- discovery of up to 32 processes on this host (the rmw uses the same number) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaces>
          <allowlist>
            <interface name="127.0.0.1"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="suture_perception_local" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>suture_shm</transport_id>
          <transport_id>suture_udp_lo</transport_id>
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
