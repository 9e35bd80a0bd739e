<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS participant profile of every fad process (fad_ros/dds_profile.py).
     Shared memory as Fast DDS builds it but for three sizes, all for a reader whose
     process stops for a while (a recorder SIGSTOPped, swapped out, held by a debugger):
     - healthy_check_timeout_ms (default 1000): how long a listener may be silent before
       its port is written off. With 1 s, a recorder stopped for 7 s in a realtime run
       stalled the plant's traffic to its live peers for 500 ms (the controller went
       safe) in 5 of 7 tries, and got nothing more once continued; with 60 s, in 2 of 17
       tries of 3 s and 7 s stops (not understood further).
     - port_queue_capacity (512) and segment_size (512 KiB): room for what is sent to a
       stopped reader and for the burst of repairs once it continues (a 3 s stop lost
       10-20 samples in 2 of 2 tries at the default sizes, none in 2 of 2 at these).
     docs/faults.md has the rest. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>fad_shm</transport_id>
        <type>SHM</type>
        <healthy_check_timeout_ms>60000</healthy_check_timeout_ms>
        <segment_size>4194304</segment_size>
        <port_queue_capacity>4096</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>fad_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="fad_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>fad_shm</transport_id>
          <transport_id>fad_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
