<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of wheelchair_ros for the discovery ranges subnet and system_default (a
     multi-machine lab): Fast DDS's own transports on every interface, and 30 initial discovery
     announcements 100 ms apart (instead of 5 that are often missed, then one every 3 s), so that
     two processes match in well under a second. localhost and off use fastdds_profile.xml. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="wheelchair_ros_participant" is_default_profile="true">
      <rtps>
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
