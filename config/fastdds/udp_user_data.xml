<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (2.14, ROS 2 Jazzy) profile: this process receives topic data over loopback UDP,
  not shared memory. Use it for a process that may be killed (the recorder above all), with
  FASTRTPS_DEFAULT_PROFILES_FILE=<this file>: killed inside a shared-memory receive, a
  process leaves the lock of its receive port held, and every local publisher to it then
  blocks for 1 s per attempt (2 to 6 s measured) before Fast DDS gives the port up.
  Discovery and sending are unchanged (docs/FAULTS.md).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="udp_user_data" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
