"""The closed loop across processes over DDS on loopback (``ptczd-cosim robot`` /
``controller``), every process started here and bounded in time.

* lockstep, both ends in their own processes: the numbers of the two-part co-simulation
  (:func:`ptczd_cosim.realtime.run_split`) bit for bit;
* the controller against a robot driven from this process that injects faults: duplicate,
  late and malformed samples counted and not used, the commands' bytes decoded by ``rosbags``
  (an independent implementation of ROS 2's serialisation), and the watchdog: the robot goes
  silent and the controller holds (publishes nothing more) and ends with its error within
  the declared periods;
* the robot against a controller that goes silent: it holds the last command and ends;
* Ctrl-C on either end, paced: that end stops with its data, the other ends cleanly with its.

Cyclone DDS runs on the project's loopback configuration (``CYCLONEDDS_URI``), each test on a
domain of its own.
"""

from __future__ import annotations

import itertools
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from ptczd_cosim.realtime import run_split  # noqa: E402
from ptczd_cosim.results import SimulationResult  # noqa: E402
from ptczd_cosim.ros.dds import LOOPBACK_CONFIG  # noqa: E402

ROBOT = ("plant", "sensor", "enc_a", "enc_b")
#: the longest a test waits for a process (s): start-up (imports, FMUs, discovery) on this
#: loaded 2-core machine takes a few seconds
PROCESS_TIMEOUT = 90
#: declared watchdog of the fault tests (periods of 1 ms)
WATCHDOG = 20
_domains = itertools.count(150 + os.getpid() % 40)


@pytest.fixture
def loop(lissajous_models, tmp_path, monkeypatch):
    """The scenario, a binding with the tests' watchdog, a fresh domain and the loopback
    configuration for this process and the ones it starts."""
    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK_CONFIG.as_uri())
    ssd = lissajous_models / "cdr_lissajous.ssd"
    text = (lissajous_models / "dds" / "cdr_lissajous.toml").read_text()
    binding = tmp_path / "binding.toml"
    binding.write_text(text.replace("watchdog_periods = 100", f"watchdog_periods = {WATCHDOG}"))
    assert f"watchdog_periods = {WATCHDOG}" in binding.read_text()
    return ssd, binding, next(_domains)


def _start(side, loop, out, *args):
    ssd, binding, domain = loop
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "ptczd_cosim", side, str(ssd), "--dds", str(binding), "--out",
         str(out), "--domain", str(domain), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _finish(proc, timeout=PROCESS_TIMEOUT):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"{proc.args[3]} still running after {timeout} s:\n{err[-3000:]}")
    return proc.returncode, out + err


def _reader(loop, topic):
    """A bare DDS reader of ``rt/<topic>`` (a third participant, as ``ros2 topic echo`` would
    be): ``take()`` gives the raw CDR bytes of the samples."""
    from cyclonedds import _clayer
    from cyclonedds.core import InstanceState, SampleState, ViewState
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from ptczd_cosim.ros.config import load_binding
    from ptczd_cosim.ros.dds import DdsNode
    from ptczd_cosim.ros.messages import dds_type
    from ptczd_cosim.ssp import read_ssd

    ssd, binding, domain = loop
    spec = next(t for t in load_binding(binding, read_ssd(ssd)).topics
                if t.name == topic)
    dp = DomainParticipant(domain)
    qos = DdsNode.qos(spec)
    reader = DataReader(dp, Topic(dp, spec.dds_name, dds_type(spec.msg), qos=qos), qos=qos)
    mask = int(SampleState.Any | ViewState.Any | InstanceState.Any)

    def take():
        got = _clayer.ddspy_take(reader._ref, mask, 64)
        return [] if isinstance(got, int) else [d for d, info in got if info.valid_data]

    return dp, take


def test_lockstep_loop_is_the_split_cosimulation(loop, tmp_path):
    """Both ends in their own processes, lockstep: each side's result equals that of the
    two-part co-simulation value for value, and every command was received once."""
    stop = 0.3
    robot = _start("robot", loop, tmp_path / "r.npz", "--stop-time", str(stop), "--lockstep")
    controller = _start("controller", loop, tmp_path / "c.npz", "--stop-time", str(stop))
    (rc_c, log_c), (rc_r, log_r) = _finish(controller), _finish(robot)
    assert (rc_r, rc_c) == (0, 0), log_r + log_c
    ref_robot, ref_controller = run_split(loop[0], ROBOT, stop_time=stop)
    for ref, path in ((ref_robot, "r.npz"), (ref_controller, "c.npz")):
        got = SimulationResult.from_npz(tmp_path / path)
        assert len(got) == len(ref) == 301
        for name in ref.names:
            np.testing.assert_array_equal(got[name], ref[name], err_msg=f"{path}: {name}")
    counts = SimulationResult.from_npz(tmp_path / "r.npz").metadata["realtime"]["topics"]
    assert counts["rt/joint_commands"]["used"] == 300
    # the tip's source timestamp (the robot's write, read by the C side from DDS's sample
    # info) comes before the controller took it: from it to the command is the longer time
    rt = SimulationResult.from_npz(tmp_path / "c.npz").metadata["realtime"]
    assert 0 < rt["response_p50_us"] <= rt["written_to_published_p50_us"] < 1e6, rt
    assert {k: v for k, v in counts["rt/joint_commands"].items()
            if k not in ("received", "used")} == dict.fromkeys(
        ("duplicate", "late", "skipped", "malformed"), 0)


def _wait(side, until, what):
    while not until():
        if time.monotonic() > side.deadline:
            pytest.fail(f"no {what} within {PROCESS_TIMEOUT} s")
        side.node.wait(2_000_000)


def test_controller_counts_faults_and_its_watchdog_ends_it(loop, tmp_path):
    """A robot driven from here steps in lockstep with the controller process and injects a
    duplicate, a late and three malformed samples (NaN, wrong length, infinity; another message
    type DDS refuses before it is sent), then goes silent with its writers still there."""
    from cyclonedds.core import DDSException

    from ptczd_cosim.ros.messages import Codec, FieldRef
    from ptczd_cosim.ros.side import Side

    typestore = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
    ssd, binding, domain = loop
    n_sets = 60
    controller = _start("controller", loop, tmp_path / "c.npz", "--stop-time", "1")
    commands = []  # decoded by rosbags: (stamp ns, position)
    with Side(ssd, binding, "robot", stop_time=1, domain=domain) as side:
        side.initialize()
        side.deadline = time.monotonic() + PROCESS_TIMEOUT
        node, inbox = side.node, side.inbox
        _wait(side, lambda: node.readers_matched() and node.writers_matched(), "controller")
        u = np.zeros(len(side.part.input_names))
        topics = [t.name for t in node.published]
        joints = topics.index("joint_states")

        def command(k):  # wait for the command stamped t_k, decode it twice, use it
            def arrived():
                for raw, info in node.take(0):
                    if not info.valid_data:
                        continue
                    msg = typestore.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
                    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    assert msg.header.frame_id == "cdr_base"
                    assert list(msg.name) == [f"tendon_{s}{i}" for s in "ab" for i in (1, 2, 3)]
                    stamp_ours, values = inbox.codecs[0].decode(raw)
                    assert stamp_ours == stamp
                    np.testing.assert_array_equal(values, msg.position)
                    commands.append((stamp, np.array(msg.position)))
                return commands and commands[-1][0] == side.stamp(k)
            _wait(side, arrived, f"command for t_{k}")
            inbox.routes[0].apply(commands[-1][1], u)

        command(0)
        y_sent = []
        for k in range(n_sets):
            side.publish(k)
            y_sent.append(side.part.outputs())
            if k == 10:  # the same samples again
                side.publish(k)
            if k == 20:  # this period's values stamped five periods back
                y = side.part.outputs()
                for i, codec in enumerate(side.codecs):
                    node.write(i, codec.encode(side.stamp(k - 5), y[side.out_index[i]]))
            if k in (30, 31, 32):  # one malformed joint_states a period
                good = side.codecs[joints]
                y = side.part.outputs()[side.out_index[joints]]
                stamp = side.stamp(k) + 1
                if k == 30:
                    raw = good.encode(stamp, np.where(np.arange(12) == 4, np.nan, y))
                elif k == 31:
                    raw = Codec(good.msg, [FieldRef("position", i) for i in range(5)],
                                good.frame_id).encode(stamp, y[:5])
                else:
                    # another message type: DDS itself refuses it on a JointState topic (its
                    # writer checks the payload against the topic's type; tests of the codec
                    # reject it too), so an infinity comes instead
                    wrong = Codec("geometry_msgs/msg/PointStamped", [
                        FieldRef(f"point.{c}") for c in "xyz"], good.frame_id)
                    with pytest.raises(DDSException, match="BAD_PARAMETER"):
                        node.write(joints, wrong.encode(stamp, y[:3]))
                    raw = good.encode(stamp, np.where(np.arange(12) == 7, -np.inf, y))
                node.write(joints, raw)
            command(k + 1)
            side.part.set_inputs(u)
            assert side.part.step()
        silent_since = time.monotonic()
        rc, log = _finish(controller)
        ended_after = time.monotonic() - silent_since
        time.sleep(0.05)
        # the controller held: nothing after t_{n_sets}
        late_commands = [d for d, info in node.take(0) if info.valid_data]
    assert rc == 1, log
    assert not (tmp_path / "c.npz").exists()
    result = SimulationResult.from_npz(tmp_path / "c.failed.npz")
    rt = result.metadata["realtime"]
    assert "watchdog" in result.reason and "holding the last command" in result.reason
    # it ends within the declared periods: detected WATCHDOG periods after the last sample,
    # late by at most SLACK_MS (a waiting process at nice 15 on this loaded 2-core machine can
    # wait tens of ms for a CPU)
    slack_ms = 100
    assert WATCHDOG <= rt["watchdog_detected_after_ms"] <= WATCHDOG + slack_ms
    assert ended_after < PROCESS_TIMEOUT
    assert late_commands == []
    assert [s for s, _ in commands] == [side.stamp(k) for k in range(n_sets + 1)]
    # the faults were counted, never used
    counts = rt["topics"]
    for i, name in enumerate(topics):
        c = counts[f"rt/{name}"]
        assert (c["duplicate"], c["late"]) == (1, 1), (name, c)
        assert c["malformed"] == (3 if i == joints else 0), (name, c)
        assert c["used"] == n_sets and c["skipped"] == 0, (name, c)
        assert c["received"] == n_sets + 2 + c["malformed"]
    assert len(rt["rejected"]) == 3
    assert rt["periods_without_samples"] == 0
    # each set the controller stepped with is the one sent for its period (an input is
    # recorded at the point its step ends: row k + 1 holds the set of t_k)
    assert len(result) == n_sets + 1
    y_sent = np.array(y_sent)
    out_pos = {n: i for i, n in enumerate(side.part.output_names)}
    spec = next(t for t in side.binding.topics if t.name == "tip")
    for source, targets in zip(spec.sources, spec.targets, strict=True):
        (target, factor, offset), = targets
        np.testing.assert_array_equal(result[target][1:],
                                      factor * y_sent[:, out_pos[source]] + offset)
    # and its commands are its recorded outputs
    np.testing.assert_array_equal(np.array([c for _, c in commands])[:, 2],
                                  result["controller.phi[3]"])


def test_robot_holds_the_last_command_when_the_controller_goes_silent(loop, tmp_path):
    """A controller driven from here publishes its command for t0 and nothing more: the paced
    robot holds that command and its watchdog ends it after the declared periods."""
    from ptczd_cosim.ros.side import Side

    ssd, binding, domain = loop
    # (the robot spins the last 0.3 ms before each deadline: the spinning wait's path)
    robot = _start("robot", loop, tmp_path / "r.npz", "--stop-time", "1", "--spin", "0.0003")
    with Side(ssd, binding, "controller", stop_time=1, domain=domain) as side:
        side.initialize()
        side.deadline = time.monotonic() + PROCESS_TIMEOUT
        _wait(side, lambda: side.node.readers_matched() and side.node.writers_matched(),
              "robot")
        side.publish(0)
        first = side.part.outputs()
        rc, log = _finish(robot)
    assert rc == 1, log
    result = SimulationResult.from_npz(tmp_path / "r.failed.npz")
    assert result.reason.startswith(f"watchdog: no command for {WATCHDOG} periods")
    # period 0 steps on the command for t0, the next WATCHDOG periods hold it, then it ends
    assert len(result) == 1 + 1 + WATCHDOG
    held = np.stack([result[f"plant.phi_cmd[{i}]"] for i in range(1, 7)], axis=1)
    pos = [side.part.output_names.index(f"controller.phi[{i}]") for i in range(1, 7)]
    # (row 0 is the point before any input was set)
    np.testing.assert_array_equal(held[1:], np.tile(first[pos], (len(result) - 1, 1)))
    assert result.metadata["realtime"]["commands_late"] == WATCHDOG
    assert result.metadata["realtime"]["spin_s"] == 0.0003


@pytest.mark.parametrize("interrupted", ["robot", "controller"])
def test_ctrl_c_on_either_end_ends_both_with_their_data(loop, tmp_path, interrupted):
    """Both ends for a minute of simulated time, in lockstep and with a watchdog of 5 s (the
    stop must come from the signal, not from this loaded machine's stalls); once the robot's
    samples have reached t = 0.2 s (a third participant reads rt/tip), SIGINT to one end: it
    stops with status 130 and the points it computed, the other sees it leave and stops with
    its own."""
    binding = loop[1]
    binding.write_text(binding.read_text().replace(f"watchdog_periods = {WATCHDOG}",
                                                   "watchdog_periods = 5000"))
    ends = {"robot": _start("robot", loop, tmp_path / "robot.npz", "--stop-time", "60",
                            "--lockstep"),
            "controller": _start("controller", loop, tmp_path / "controller.npz",
                                 "--stop-time", "60")}
    dp, take = _reader(loop, "tip")
    try:
        newest, t_end = 0, time.monotonic() + PROCESS_TIMEOUT
        while newest < 200_000_000 and time.monotonic() < t_end:
            for raw in take():  # header.stamp: sec, nanosec after the encapsulation
                sec, nsec = struct.unpack_from("<iI", raw, 4)
                newest = max(newest, sec * 10**9 + nsec)
            if any(p.poll() is not None for p in ends.values()):
                break
            time.sleep(0.01)
        if newest < 200_000_000:
            for proc in ends.values():
                proc.send_signal(signal.SIGINT)
            logs = "".join(_finish(proc, 30)[1] for proc in ends.values())
            pytest.fail(f"the loop did not reach t = 0.2 s (t = {newest / 1e9} s):\n{logs}")
        ends[interrupted].send_signal(signal.SIGINT)
        codes = {side: _finish(proc, 30) for side, proc in ends.items()}
    finally:
        for proc in ends.values():
            if proc.poll() is None:
                proc.kill()
        dp.__del__()
    other = "controller" if interrupted == "robot" else "robot"
    assert codes[interrupted][0] == 130, codes[interrupted][1]
    assert codes[other][0] == 1, codes[other][1]
    for side in ends:
        assert not (tmp_path / f"{side}.npz").exists()
        result = SimulationResult.from_npz(tmp_path / f"{side}.failed.npz")
        assert result.status == "stopped" and len(result) > 200
        assert np.isfinite(result.data.view(np.float64)).all()
    reason = SimulationResult.from_npz(tmp_path / f"{other}.failed.npz").reason
    assert f"the {interrupted} left" in reason
    assert SimulationResult.from_npz(tmp_path / f"{interrupted}.failed.npz").reason.startswith(
        "interrupted (SIGINT)")


#: ROS 2's two QoS profiles a robot node publishes and subscribes with (rmw/qos_profiles.h):
#: rmw_qos_profile_default (reliable, keep last 10) and rmw_qos_profile_sensor_data (best
#: effort, keep last 5); both volatile, with no deadline
ROS2_PROFILES = {"default": ("reliable", 10), "sensor_data": ("best_effort", 5)}


def test_ros2_nodes_with_either_qos_profile_match_the_controller(loop):
    """A robot node that publishes the tip and joint topics, and subscribes the commands, with
    ROS 2's default or its sensor-data QoS is matched by the controller's readers and writer:
    DDS's requested-offered rules as Cyclone DDS applies them (a requested deadline or a
    reliable reader would refuse a publisher with ROS 2's default or sensor-data QoS)."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    from ptczd_cosim.ros.config import load_binding
    from ptczd_cosim.ros.dds import DdsNode
    from ptczd_cosim.ros.messages import dds_type
    from ptczd_cosim.ssp import read_ssd

    ssd, binding_path, domain = loop
    binding = load_binding(binding_path, read_ssd(ssd))
    with DdsNode(binding, "controller", domain) as node:
        robot = DomainParticipant(domain)
        ends = []
        for reliability, depth in ROS2_PROFILES.values():
            qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)) if reliability ==
                      "reliable" else Policy.Reliability.BestEffort,
                      Policy.History.KeepLast(depth), Policy.Durability.Volatile)
            for spec in node.subscribed:
                ends.append(DataWriter(robot, Topic(robot, spec.dds_name, dds_type(spec.msg)),
                                       qos=qos))
            for spec in node.published:
                ends.append(DataReader(robot, Topic(robot, spec.dds_name, dds_type(spec.msg)),
                                       qos=qos))
        deadline = time.monotonic() + 10.0  # discovery on loopback takes well under a second

        def counts():
            return ([r.get_subscription_matched_status().current_count for r in node.readers],
                    [w.get_publication_matched_status().current_count for w in node.writers])

        n = len(ROS2_PROFILES)
        while counts() != ([n] * len(node.readers), [n] * len(node.writers)):
            if time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert counts() == ([n] * len(node.readers), [n] * len(node.writers)), (
            f"matched (readers, writers): {counts()}; expected each by the {n} profiles")
        del ends, robot
