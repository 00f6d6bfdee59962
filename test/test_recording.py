"""MCAP recording: files read back by mcap_ros2's own decoder (as Foxglove does, from the
schema text alone) and by rclpy (the CDR bytes), no rclpy.init needed."""
import re

import pytest
from builtin_interfaces.msg import Duration, Time
from energy_planner_msgs.action import PlanTrajectory
from energy_planner_msgs.msg import Schedule, ScheduledTask
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from energy_planner.nodes.recording import McapRecorder, message_definition, message_type_name

JOINTS = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint',
          'wrist_1_joint', 'wrist_2_joint', 'wrist_3_joint']


def read_decoded(path):
    """(schema, channel, message, decoded message) of every record, in log-time order."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return list(reader.iter_decoded_messages())


def trajectory(start_sec: int, offset: float) -> JointTrajectory:
    points = [JointTrajectoryPoint(positions=[offset + 0.1 * k + 0.01 * j for j in range(6)],
                                   velocities=[0.5 * k - 0.02 * j for j in range(6)],
                                   accelerations=[-0.25 * k] * 6, effort=[],
                                   time_from_start=Duration(sec=k, nanosec=250_000_000 * k))
              for k in range(4)]
    return JointTrajectory(header=Header(stamp=Time(sec=start_sec, nanosec=5), frame_id='base'),
                           joint_names=JOINTS, points=points)


def schedule(n: int) -> Schedule:
    tasks = [ScheduledTask(object_id=f'box{k}', sequence=k, robot_id='ur10_a' if k % 2 else '',
                           status=ScheduledTask.DONE if k % 2 else ScheduledTask.UNSCHEDULABLE,
                           reason='' if k % 2 else 'window closed',
                           start=Time(sec=10 + k, nanosec=1000 * k),
                           finish=Time(sec=12 + k, nanosec=7), execution_time_s=1.5 + k,
                           predicted_energy=100.0 + k, realized_energy=98.25 + k)
             for k in range(n + 1)]
    return Schedule(header=Header(stamp=Time(sec=3, nanosec=n), frame_id='cell'),
                    objective=1, tasks=tasks, robot_ids=['ur10_a', 'ur10_b'],
                    timelines=[trajectory(10, 0.0), trajectory(11, -1.0 * n)],
                    predicted_energy=1234.5, realized_energy=1200.125, idle_energy=33.0,
                    baseline_energy=2000.0, missing_sequences=[7, 9], duplicate_sequences=[n])


def assert_trajectory(decoded, written):
    assert decoded.header.frame_id == written.header.frame_id
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (
        written.header.stamp.sec, written.header.stamp.nanosec)
    assert list(decoded.joint_names) == list(written.joint_names)
    assert len(decoded.points) == len(written.points)
    for got, want in zip(decoded.points, written.points):
        for field in ('positions', 'velocities', 'accelerations', 'effort'):
            assert list(getattr(got, field)) == list(getattr(want, field))
        assert (got.time_from_start.sec, got.time_from_start.nanosec) == (
            want.time_from_start.sec, want.time_from_start.nanosec)


def assert_schedule(decoded, written):
    assert decoded.header.frame_id == written.header.frame_id
    assert decoded.objective == written.objective
    assert list(decoded.robot_ids) == list(written.robot_ids)
    for field in ('predicted_energy', 'realized_energy', 'idle_energy', 'baseline_energy'):
        assert getattr(decoded, field) == getattr(written, field)
    assert list(decoded.missing_sequences) == list(written.missing_sequences)
    assert list(decoded.duplicate_sequences) == list(written.duplicate_sequences)
    assert len(decoded.tasks) == len(written.tasks)
    for got, want in zip(decoded.tasks, written.tasks):
        for field in ('object_id', 'sequence', 'robot_id', 'status', 'reason',
                      'execution_time_s', 'predicted_energy', 'realized_energy'):
            assert getattr(got, field) == getattr(want, field)
        for field in ('start', 'finish'):
            assert (getattr(got, field).sec, getattr(got, field).nanosec) == (
                getattr(want, field).sec, getattr(want, field).nanosec)
    assert len(decoded.timelines) == len(written.timelines)
    for got, want in zip(decoded.timelines, written.timelines):
        assert_trajectory(got, want)


@pytest.fixture
def recording(tmp_path):
    """A file with two schedules and three trajectories on two topics, and what was written."""
    path = tmp_path / 'cell.mcap'
    written = [('/schedule', schedule(1), 1_000), ('/ur10_a/trajectory', trajectory(1, 0.5), 1_500),
               ('/ur10_a/trajectory', trajectory(2, 0.7), 2_000), ('/schedule', schedule(2), 2_500),
               ('/ur10_b/trajectory', trajectory(3, -0.2), 3_000)]
    with McapRecorder(path) as recorder:
        for topic, msg, stamp in written:
            recorder.write(topic, msg, stamp)
    return path, written


def test_mcap_ros2_decodes_what_was_written(recording):
    path, written = recording
    read = read_decoded(path)
    assert [(c.topic, m.log_time) for _, c, m, _ in read] == [(t, s) for t, _, s in written]
    for (schema, _, _, decoded), (_, msg, _) in zip(read, written):
        assert schema.name == message_type_name(msg)
        if isinstance(msg, Schedule):
            assert_schedule(decoded, msg)
        else:
            assert_trajectory(decoded, msg)


def test_the_file_follows_the_ros2_profile(recording):
    path, written = recording
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        # one schema per type and one channel per topic, however many messages
        assert sorted(s.name for s in summary.schemas.values()) == [
            'energy_planner_msgs/msg/Schedule', 'trajectory_msgs/msg/JointTrajectory']
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert sorted(c.topic for c in summary.channels.values()) == [
            '/schedule', '/ur10_a/trajectory', '/ur10_b/trajectory']
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert summary.statistics.message_count == len(written)
        # the payloads are rclpy's CDR: rclpy reads them back into equal messages
        for (_, _, message), (_, msg, _) in zip(reader.iter_messages(), written):
            assert deserialize_message(message.data, type(msg)) == msg


def test_schema_text_holds_each_nested_type_once(recording):
    path, _ = recording
    with open(path, 'rb') as stream:
        schemas = {s.name: s.data.decode() for s in make_reader(stream).get_summary()
                   .schemas.values()}
    text = schemas['energy_planner_msgs/msg/Schedule']
    assert text == message_definition('energy_planner_msgs/msg/Schedule')
    nested = re.findall(r'^MSG: (\S+)$', text, flags=re.MULTILINE)
    assert sorted(nested) == sorted({
        'std_msgs/Header', 'builtin_interfaces/Time', 'energy_planner_msgs/ScheduledTask',
        'trajectory_msgs/JointTrajectory', 'trajectory_msgs/JointTrajectoryPoint',
        'builtin_interfaces/Duration'})
    # each section is introduced by a line of exactly 80 '='
    assert len(re.findall(r'^={80}\nMSG: ', text, flags=re.MULTILINE)) == len(nested)
    assert len(re.findall(r'^=+$', text, flags=re.MULTILINE)) == len(nested)
    assert text.startswith('# The cell\'s schedule')
    assert 'ScheduledTask[] tasks' in text and 'uint8 UNSCHEDULABLE=3' in text
    nested = re.findall(r'^MSG: (\S+)$', schemas['trajectory_msgs/msg/JointTrajectory'],
                        flags=re.MULTILINE)
    assert nested == ['std_msgs/Header', 'builtin_interfaces/Time',
                      'trajectory_msgs/JointTrajectoryPoint', 'builtin_interfaces/Duration']


def test_action_feedback_is_read_from_the_action_file(tmp_path):
    feedback = PlanTrajectory.Feedback(iteration=12, cost=3.5, max_violation=1e-9,
                                       elapsed_s=0.25)
    assert message_type_name(feedback) == 'energy_planner_msgs/action/PlanTrajectory_Feedback'
    with McapRecorder(tmp_path / 'feedback.mcap', compression='none') as recorder:
        recorder.write('/plan_trajectory/feedback', feedback, 42)
    ((schema, _, _, decoded),) = read_decoded(tmp_path / 'feedback.mcap')
    assert (decoded.iteration, decoded.cost, decoded.max_violation,
            decoded.elapsed_s) == (12, 3.5, 1e-9, 0.25)
    assert '---' not in schema.data.decode()


def test_bad_writes_raise(tmp_path):
    recorder = McapRecorder(tmp_path / 'bad.mcap')
    recorder.write('/trajectory', trajectory(0, 0.0), 0)
    with pytest.raises(ValueError, match='topic /trajectory carries trajectory_msgs/msg/Joint'):
        recorder.write('/trajectory', schedule(0), 1)
    with pytest.raises(ValueError, match='log_time_ns'):
        recorder.write('/trajectory', trajectory(0, 0.0), -1)
    with pytest.raises(ValueError, match='log_time_ns'):
        recorder.write('/trajectory', trajectory(0, 0.0), 1.5)
    with pytest.raises(ValueError, match='msg must be a ROS 2 message'):
        recorder.write('/other', {'positions': [0.0]}, 1)
    with pytest.raises(ValueError, match='topic'):
        recorder.write('', trajectory(0, 0.0), 1)
    recorder.close()
    recorder.close()
    with pytest.raises(RuntimeError, match='closed'):
        recorder.write('/trajectory', trajectory(0, 0.0), 2)
    assert len(read_decoded(tmp_path / 'bad.mcap')) == 1
    with pytest.raises(ValueError, match='compression'):
        McapRecorder(tmp_path / 'x.mcap', compression='gzip')


def test_file_is_complete_after_an_exception_in_the_block(tmp_path):
    with pytest.raises(KeyError):
        with McapRecorder(tmp_path / 'partial.mcap') as recorder:
            recorder.write('/trajectory', trajectory(0, 0.0), 5)
            raise KeyError('stop')
    ((_, _, message, _),) = read_decoded(tmp_path / 'partial.mcap')
    assert message.log_time == 5
