<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of wheelchair_ros for the discovery ranges localhost and off (the default).
     * Transports: UDPv4 restricted to the loopback interface (every receiving socket binds
       127.0.0.1, none 0.0.0.0) and shared memory. Listed first, so that these sockets take the
       participant's ports before the UDPv4 transport that rmw_fastrtps 9.3 appends in LOCALHOST
       mode (that one has no interface list; it keeps two send-only sockets, see docs/reliability.md).
     * Discovery: 30 initial announcements 100 ms apart (instead of 5 that are often missed, then one
       every 3 s), so that two processes match in well under a second.
     The discovery range itself comes from ROS_AUTOMATIC_DISCOVERY_RANGE; `subnet` and
     `system_default` use fastdds_profile_subnet.xml, which has no interface restriction. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>wheelchair_ros_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>wheelchair_ros_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="wheelchair_ros_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>wheelchair_ros_udp_loopback</transport_id>
          <transport_id>wheelchair_ros_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
