"""The ROS 2 messages of ``ptczd_cosim.ros``: our CDR codec against cyclonedds's serialiser and
against ``rosbags`` (an independent implementation of ROS 2's serialisation), the rejection of
malformed samples, the TOML binding's checks and the MCAP recording read back."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from ptczd_cosim.errors import SystemInputError  # noqa: E402
from ptczd_cosim.ros.messages import (  # noqa: E402
    CDR_LE,
    Codec,
    FieldRef,
    MalformedSample,
    dds_type,
    dds_type_name,
    schema_text,
)

TYPESTORE = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)
frames = st.text(alphabet="abcdefgh_/0123", max_size=9)


def _joint_codec(n: int, seqs=("position", "velocity"), frame="base") -> Codec:
    fields = [FieldRef(s, i) for s in seqs for i in range(n)]
    return Codec("sensor_msgs/msg/JointState", fields, frame, [f"j{i}" for i in range(n)])


def _cyclone_joint_state(stamp, frame, names, position, velocity, effort):
    T = dds_type("sensor_msgs/msg/JointState")
    H, Time = dds_type("std_msgs/msg/Header"), dds_type("builtin_interfaces/msg/Time")
    sec, nsec = divmod(stamp, 10**9)
    return T(header=H(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame), name=list(names),
             position=list(position), velocity=list(velocity), effort=list(effort)).serialize()


@given(stamp=stamps, frame=frames, n=st.integers(1, 7), data=st.data())
def test_joint_state_bytes_are_ros2s(stamp, frame, n, data):
    """The bytes equal cyclonedds's own XCDR1 serialisation of its IDL type and decode under
    rosbags (independent of both) to the same stamp, frame, names and values."""
    values = np.array(data.draw(st.lists(finite, min_size=2 * n, max_size=2 * n)))
    codec = _joint_codec(n, frame=frame)
    raw = codec.encode(stamp, values)
    assert raw[:4] == CDR_LE
    names = [f"j{i}" for i in range(n)]
    assert raw == _cyclone_joint_state(stamp, frame, names, values[:n], values[n:], [])
    msg = TYPESTORE.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    assert (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, msg.header.frame_id,
            list(msg.name)) == (stamp, frame, names)
    np.testing.assert_array_equal(np.concatenate([msg.position, msg.velocity]), values)
    assert len(msg.effort) == 0
    got_stamp, got = codec.decode(raw)
    assert got_stamp == stamp
    np.testing.assert_array_equal(got, values)


@pytest.mark.parametrize("msg, sub", [("geometry_msgs/msg/PointStamped", "point"),
                                      ("geometry_msgs/msg/Vector3Stamped", "vector")])
@given(stamp=stamps, frame=frames, xyz=st.lists(finite, min_size=3, max_size=3))
def test_stamped_vectors_are_ros2s(msg, sub, stamp, frame, xyz):
    codec = Codec(msg, [FieldRef(f"{sub}.{c}") for c in "zxy"], frame)  # any order
    values = np.array(xyz)
    raw = codec.encode(stamp, values)
    decoded = TYPESTORE.deserialize_cdr(raw, msg)
    inner = getattr(decoded, sub)
    assert [inner.z, inner.x, inner.y] == xyz
    assert decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec == stamp
    T = dds_type(msg)
    H, Time = dds_type("std_msgs/msg/Header"), dds_type("builtin_interfaces/msg/Time")
    V = dds_type(f"geometry_msgs/msg/{'Point' if sub == 'point' else 'Vector3'}")
    sec, nsec = divmod(stamp, 10**9)
    ref = T(H(Time(sec, nsec), frame), V(x=xyz[1], y=xyz[2], z=xyz[0])).serialize()
    assert raw == ref
    np.testing.assert_array_equal(codec.decode(raw)[1], values)


def test_type_names_are_rmw_cyclonedds_cpps():
    assert dds_type_name("sensor_msgs/msg/JointState") == "sensor_msgs::msg::dds_::JointState_"
    assert dds_type("geometry_msgs/msg/PointStamped").__idl_typename__ == \
        "geometry_msgs::msg::dds_::PointStamped_"


def test_schema_is_what_rosbags_reads():
    """The MCAP schema text parses as ROS 2 .msg definitions into the types rosbags knows."""
    from rosbags.typesys import get_types_from_msg

    text = schema_text("sensor_msgs/msg/JointState")
    main, *rest = text.split("=" * 80 + "\n")
    types = get_types_from_msg(main, "sensor_msgs/msg/JointState")
    fields = [f[0] for f in types["sensor_msgs/msg/JointState"][1]]
    assert fields == ["header", "name", "position", "velocity", "effort"]
    assert [r.splitlines()[0] for r in rest] == ["MSG: std_msgs/Header",
                                                 "MSG: builtin_interfaces/Time"]


def _malformed_samples():
    codec = _joint_codec(3, frame="base")
    good = codec.encode(5, np.arange(6.0))
    names = ["j0", "j1", "j2"]
    return codec, {
        "a NaN": codec.encode(5, np.array([0, 1, np.nan, 3, 4, 5.0])),
        "an infinity": codec.encode(5, np.array([0, 1, 2, np.inf, 4, 5.0])),
        "wrong length": _cyclone_joint_state(5, "base", names, [0, 1], [0, 1, 2], []),
        "truncated": good[:-8],
        "empty": b"",
        "big endian": b"\x00\x00" + good[2:],
        "another frame": _joint_codec(3, frame="other").encode(5, np.arange(6.0)),
        "garbage": bytes(range(40)),
    }


@pytest.mark.parametrize("case", sorted(_malformed_samples()[1]))
def test_malformed_samples_are_rejected(case):
    codec, samples = _malformed_samples()
    with pytest.raises(MalformedSample, match="JointState"):
        codec.decode(samples[case])


@pytest.mark.parametrize("fields, match", [
    ([FieldRef("position", 0), FieldRef("position", 2)], "indices"),
    ([FieldRef("position")], r"position\[INDEX\]"),
    ([FieldRef("torque", 0)], "no numeric field"),
    ([FieldRef("position", 0), FieldRef("position", 0)], "twice"),
])
def test_bad_field_mappings_are_refused(fields, match):
    with pytest.raises(ValueError, match=match):
        Codec("sensor_msgs/msg/JointState", fields, "base")


def test_the_binding_covers_every_crossing_connection(tmp_path):
    from ptczd_cosim.ros.config import load_binding
    from ptczd_cosim.ssp import read_ssd
    from ptczd_cosim.study import models_dir

    models = models_dir()
    structure = read_ssd(models / "cdr_lissajous.ssd")
    text = (models / "dds" / "cdr_lissajous.toml").read_text()
    b = load_binding(models / "dds" / "cdr_lissajous.toml", structure)
    assert b.robot == ("plant", "sensor", "enc_a", "enc_b")
    assert b.controller == ("reference", "controller")
    assert len(b.inputs("controller")) == 27 and len(b.inputs("robot")) == 6
    # drop the tip_velocity topic: its three connections are then carried by none
    start = text.index('[[topics]]\nname = "tip_velocity"')
    cut = text[:start] + text[text.index("[[topics]]", start + 1):]
    (tmp_path / "b.toml").write_text(cut)
    with pytest.raises(SystemInputError, match=r"sensor.r_m_dot\[1\] -> controller.r_a_dot"):
        load_binding(tmp_path / "b.toml", structure)
    (tmp_path / "c.toml").write_text(text.replace('"point.x" = "sensor.r_m[1]"',
                                                  '"point.x" = "plant.r_a[1]"'))
    with pytest.raises(SystemInputError, match="no connection from it crosses"):
        load_binding(tmp_path / "c.toml", structure)


def test_mcap_reads_back_as_the_result(lissajous_models, tmp_path):
    """A run written as MCAP: every topic's messages decode (mcap-ros2-support's reader, and
    our codec on the raw bytes) to the recorded values at the recorded times."""
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    from ptczd_cosim.master import simulate
    from ptczd_cosim.ros.config import load_binding
    from ptczd_cosim.ros.recording import write_mcap
    from ptczd_cosim.ssp import read_ssd

    ssd = lissajous_models / "cdr_lissajous.ssd"
    result = simulate(ssd, stop_time=0.05)
    binding = load_binding(lissajous_models / "dds" / "cdr_lissajous.toml", read_ssd(ssd))
    path = tmp_path / "run.mcap"
    assert write_mcap(result, binding, path) == []
    seen = {}
    for m in read_ros2_messages(str(path)):
        seen.setdefault(m.channel.topic, []).append(m)
    assert sorted(seen) == sorted(f"/{t.name}" for t in binding.topics)
    tip = seen["/tip"]
    assert len(tip) == len(result)
    np.testing.assert_array_equal([m.ros_msg.point.y for m in tip], result["sensor.r_m[2]"])
    np.testing.assert_array_equal([m.log_time_ns for m in tip],
                                  np.round(result.time * 1e9).astype(np.int64))
    cmd = seen["/joint_commands"]
    np.testing.assert_array_equal([m.ros_msg.position[5] for m in cmd],
                                  result["controller.phi[6]"])
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        spec = next(t for t in binding.topics if t.name == "joint_states")
        codec = spec.codec(binding.frame_id)
        for _, _channel, message in reader.iter_messages(topics=["/joint_states"]):
            stamp, values = codec.decode(message.data)
            i = int(round(stamp / 1e6))
            assert values[0] == result["plant.phi[1]"][i]
