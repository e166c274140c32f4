<?xml version="1.0" encoding="UTF-8" ?>
<!--
  uavtrack's default Fast DDS participant profile (used unless FASTRTPS_DEFAULT_PROFILES_FILE
  or FASTDDS_DEFAULT_PROFILES_FILE is already set). The stock profile sends 5 initial discovery
  announcements 100 ms apart; when several processes start at once on a busy machine, some are
  lost and the peers find each other only at the next periodic announcement, about 3 s later.
  30 announcements over 3 s make a run's graph complete in about 1.5 s instead of about 4 s.
  A participant that joins later (a `uavtrack node list`, a recorder) learns of the running ones
  from their periodic announcement: every 1 s here instead of every 3 s, so graph queries
  are complete within about 1 s. The lease (20 s) is unchanged. Reliable writers send a
  heartbeat every 100 ms instead of every 3 s, so a node that waits at exit for its last
  messages to be acknowledged waits about 0.1 s, not 1-2 s (measured on a 20-step run:
  teardown 2 s -> 0.25 s). Readers answer a heartbeat after rmw_fastrtps's 5 ms: 50 ms let the
  heartbeats of a burst share one answer (a recorder's event thread: 6 us of CPU per message instead
  of 16-19), but a restarted node then waited longer for the history it joins (its recovery, median
  of 6 kills each, interleaved: base 2.1 s against 1.8 s), and the recorder's whole cost per message
  changed by 6%, within the noise. Not sending the piggybacked heartbeats saved as much, but a
  flat-out keep_all writer then waited for the periodic one to free its history (3 to 10 times slower). Everything else stays as rmw_fastrtps configures it (domain id, discovery range, transports).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="uavtrack_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="uavtrack_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
