<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for every node and test of this project: DDS traffic never leaves the machine.
  Builtin transports are off; the only transports are shared memory and UDPv4 restricted to the
  loopback interface. Discovery is unicast to 127.0.0.1 (initial peers), no multicast.
  Selected through FASTRTPS_DEFAULT_PROFILES_FILE by scripts/env.sh. Do not combine with
  ROS_AUTOMATIC_DISCOVERY_RANGE: rmw_fastrtps then adds sockets on other interfaces.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>bike_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>bike_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- initial peers without a port are tried for participant ids 0..N-1 -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="bike_loopback_participant" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>bike_shm</transport_id>
        <transport_id>bike_udp_loopback</transport_id>
      </userTransports>
      <builtin>
        <discovery_config>
          <!-- unicast-only discovery: announce often so late joiners are found fast -->
          <leaseDuration><sec>10</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
