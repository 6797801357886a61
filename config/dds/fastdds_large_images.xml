<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile for processes that publish camera-sized messages (lrcr_ros, docs/node.md).

  Fast DDS's default shared-memory transport gives each process one 512 KB segment. A message larger than that
  (a 640x480 rgb8 image is 0.92 MB, its 32FC1 disparity 1.23 MB) overruns the segment before the subscriber
  has read it: between two processes on one host such samples are lost under best-effort QoS and, under
  reliable QoS, resent only at the writer's next heartbeat, about 3 s later. The segment that matters is the
  publisher's, so give this profile to the camera driver as well as to stereo_node:

      export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix lrcr_ros)/share/lrcr_ros/config/dds/fastdds_large_images.xml

  stereo_node applies it to itself unless one of FASTRTPS_DEFAULT_PROFILES_FILE, FASTDDS_DEFAULT_PROFILES_FILE,
  FASTDDS_BUILTIN_TRANSPORTS is set, or LRCR_ROS_FASTDDS_PROFILE=off.

  16 MB holds a 1280x720 rgb8 pair (5.5 MB) and the node's outputs for it several times over. At 1920x1080
  (6.2 MB an image, 16.6 MB of disparity and attention) it carried every pair and answer in a test of one pair
  at a time; for faster streams of such images, raise segment_size (33554432 is 32 MB). Each process that loads
  the profile uses up to 16 MB of /dev/shm: a Docker container has 64 MB there unless started with a larger
  shm-size.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>lrcr_shm_16mb</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>lrcr_udpv4</transport_id>
      <type>UDPv4</type>
      <!-- as rmw_fastrtps sets it for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: up to 32 participants a host -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="lrcr_ros_large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>lrcr_shm_16mb</transport_id>
        <transport_id>lrcr_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
