<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the siamsa_ros node and its peers when images are large.
  The default shared-memory segment (512 KB) cannot hold one 800x600 rgb8 frame (1.44 MB); with
  best-effort QoS most such frames were lost between processes. This profile gives every
  participant a 32 MB shared-memory segment, with UDPv4 kept for other hosts.
  Use it in every process of the graph (camera driver, node, recorder):
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix siamsa_ros)/share/siamsa_ros/config/fastdds_large_images.xml
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>siamsa_shm_32mb</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>siamsa_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="siamsa_large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>siamsa_shm_32mb</transport_id>
        <transport_id>siamsa_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
