<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile that keeps every DDS byte on this machine: shared memory between processes, and
  UDPv4 bound to 127.0.0.1 only (no builtin transports, so no other interface is ever used).
  Used by tests, the simulation and CI together with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a
  per-run ROS_DOMAIN_ID (scripts/env.sh, wmm_control.testing). On the robot PC: see README "Networking".
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>wmm_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>wmm_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="wmm_localhost_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>wmm_shm</transport_id>
        <transport_id>wmm_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- Participant announcements every 0.5 s (Fast DDS default 3 s) and 10 initial ones at 100 ms
             (default 5): a participant that missed another's initial announcements found it only at the
             next periodic one, up to 3 s later. make sim's operator waits for the composed process's
             weld action server while the lockstep sim holds at t_1: held 2.6-2.7 s in 5 of 8 runs with
             the defaults, 0.3-0.5 s in 8 of 8 with these (interleaved, one machine, issue 15 notes). -->
        <!-- Lease 5 s (Fast DDS default 20 s): a participant that died without saying so (SIGKILL, a
             crash, a cut cable) leaves every other participant's graph 5 s later, not 20: until then its
             endpoints count as matched (`ros2 node list`, a node waiting for its subscribers, the fault
             matrix's wait for killed nodes to leave: 15 s of the suite). Still 10 announcement periods:
             only a participant starved of CPU for 5 s would be dropped, and it rejoins at its next one. -->
        <discovery_config>
          <leaseDuration><sec>5</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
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
