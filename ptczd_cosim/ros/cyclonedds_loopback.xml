<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS on the loopback interface only: no multicast, the one peer 127.0.0.1 (unicast
     discovery). The project's tests, benchmarks and examples set it through CYCLONEDDS_URI;
     docs/guide/robot.rst shows the configuration for a robot's network. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
