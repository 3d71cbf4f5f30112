"""A system's connectors bound to ROS 2 topics over DDS (Eclipse Cyclone DDS), and recording
in the robotics formats.

* :mod:`.messages`: the ROS 2 messages (definitions, DDS types, the CDR codec);
* :mod:`.config`: the TOML binding (which components are the robot, topics, QoS, fields);
* :mod:`.dds`: the DDS entities of one side (loopback configuration by default);
* :mod:`.inbox`: the samples one side receives (late, duplicate, malformed counted);
* :mod:`.side`, :mod:`.robot`, :mod:`.controller`: the two ends of the loop
  (``ptczd-cosim robot`` and ``ptczd-cosim controller``);
* :mod:`.recording`: a result written as an MCAP file with ROS 2 message encodings.

Nothing here is imported by the rest of the package; cyclonedds and mcap are imported when a
DDS node is entered or an MCAP file written (the ``ros`` extra installs them).
"""

__all__: list[str] = []
