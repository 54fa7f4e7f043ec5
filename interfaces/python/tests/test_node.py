"""Unit tests of somnav-ipc that need no graph: eq. 5, the closing of transitions, the text
fields, a payload's round trip through bytes. Run by `cargo test` (tests/tests/python.rs):
python -m unittest discover -s interfaces/python/tests"""

import ctypes
import json
import os
import unittest
from unittest import mock

from somnav_ipc import Action, ActionMsg, Decisions, Event, Flag, Percept, SensorFrame, BodyKind, reward
from somnav_ipc.graph import ENV_PLAN, GraphError, payload_of, plan
from somnav_ipc.payloads import _put_text, _text


def percept(step, body=BodyKind.SIM, collided=Flag.NO):
    return Percept(step=step, body=body, collided=collided, winner=3, quantization_error=0.25, map_len=9)


class Eq5(unittest.TestCase):
    def test_the_reward_table_by_hand(self):
        self.assertEqual(reward(Action.FORWARD, False), 0.1)
        self.assertEqual(reward(Action.BACKWARD, False), -0.8)
        self.assertEqual(reward(Action.TURN_LEFT, False), 0.0)
        self.assertAlmostEqual(reward(Action.FORWARD, True), -0.9)
        self.assertAlmostEqual(reward(Action.BACKWARD, True), -1.8)
        self.assertEqual(reward(Action.TURN_RIGHT, True), -1.0)


class Closing(unittest.TestCase):
    def test_the_next_step_of_the_same_body_closes_the_pending_transition(self):
        d = Decisions()
        a1 = d.decide(percept(10), Action.FORWARD)
        self.assertEqual((a1.step, a1.action, a1.closed, a1.winner, a1.map_len), (10, 2, Flag.NO, 3, 9))
        # Step 11 reports that the forward move of step 10 collided: R = -1 + 0.1.
        a2 = d.decide(percept(11, collided=Flag.YES), Action.TURN_LEFT, q_values=[0.5, 0, 0, -1])
        self.assertEqual((a2.closed, a2.closed_collided), (Flag.YES, Flag.YES))
        self.assertAlmostEqual(a2.closed_reward, -0.9, places=6)
        self.assertEqual(list(a2.q_values), [0.5, 0.0, 0.0, -1.0])
        # The same percept again gets the same answer; a gap or another body closes nothing.
        self.assertIs(d.decide(percept(11), Action.BACKWARD), a2)
        self.assertEqual(d.decide(percept(13), Action.FORWARD).closed, Flag.NO)
        self.assertEqual(d.decide(percept(14, body=BodyKind.KHEPERA), Action.FORWARD).closed, Flag.NO)
        self.assertEqual(d.decide(percept(15, body=BodyKind.KHEPERA), Action.FORWARD).closed, Flag.YES)

    def test_an_action_outside_the_four_is_refused(self):
        with self.assertRaises(ValueError):
            Decisions().decide(percept(1), 4)


class Text(unittest.TestCase):
    def test_texts_are_cut_at_a_character_boundary(self):
        e = Event()
        _put_text(e.process, "q-learner")
        self.assertEqual(_text(e.process), "q-learner")
        # 15 ASCII bytes then a 2-byte 'é' in a 16-byte field: the 'é' goes whole.
        _put_text(e.process, "a" * 15 + "é")
        self.assertEqual(_text(e.process), "a" * 15)


class Topics(unittest.TestCase):
    def test_a_topic_is_opened_by_its_name_or_its_payload(self):
        self.assertIs(payload_of("sensor_frame"), SensorFrame)
        self.assertIs(payload_of("action"), ActionMsg)
        self.assertIs(payload_of(Percept), Percept)
        with self.assertRaises(GraphError) as e:
            payload_of("frames")
        self.assertIn("'frames' is no topic of the graph; the topics are sensor_frame, percept", str(e.exception))


class Plan(unittest.TestCase):
    def test_the_node_is_read_from_the_memory_file_the_variable_names(self):
        node = {"name": "watch", "graph": "g", "params": {"change": list(range(40000))}}
        fd = os.memfd_create("somnav-plan")
        try:
            os.write(fd, json.dumps(node).encode())
            with mock.patch.dict(os.environ, {ENV_PLAN: f"fd:{fd}"}):
                # Read whole (past an environment string's 128 KiB), and again the same.
                self.assertEqual(plan(), node)
                self.assertEqual(plan(), node)
            with mock.patch.dict(os.environ, {ENV_PLAN: json.dumps(node)}):
                self.assertEqual(plan(), node)
        finally:
            os.close(fd)
        with mock.patch.dict(os.environ, {ENV_PLAN: "fd:987654"}):
            with self.assertRaises(GraphError) as e:
                plan()
            self.assertIn("somnav run", str(e.exception))


class Renamed(unittest.TestCase):
    def test_an_earlier_name_warns_with_the_new_one_and_still_works(self):
        import warnings

        import somnav_ipc

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from somnav_ipc import BodyTag
        self.assertIs(BodyTag, BodyKind)
        # (A from-import looks the name up twice: each look-up warns.)
        self.assertTrue(caught)
        for w in caught:
            self.assertIn("somnav_ipc.BodyTag is now somnav_ipc.BodyKind", str(w.message))
            self.assertIs(w.category, DeprecationWarning)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.assertIs(somnav_ipc.Change, somnav_ipc.MapChange)
            self.assertIs(somnav_ipc.ChangeKind, somnav_ipc.MapChangeKind)
        self.assertIn("somnav_ipc.Change is now somnav_ipc.MapChange", str(caught[0].message))
        with self.assertRaises(AttributeError):
            somnav_ipc.NoSuchThing


class Readings(unittest.TestCase):
    def test_a_frame_gives_its_n_readings_and_eight_seen_as_the_papers_three(self):
        f = SensorFrame(sensors=3)
        f.ranges[0], f.ranges[1], f.ranges[2] = 0.25, 0.5, 1.0
        self.assertEqual(f.readings(), [0.25, 0.5, 1.0])
        self.assertEqual(f.paper_readings(), [0.25, 0.5, 1.0])
        g = SensorFrame(sensors=8)
        for k, v in enumerate([1.0, 0.5, 0.25, 0.75, 0.5, 1.0, 0.0, 0.0]):
            g.ranges[k] = v
        self.assertEqual(len(g.readings()), 8)
        # The nearer of each pair 0-1, 2-3, 4-5, as the Rust side folds them.
        self.assertEqual(g.paper_readings(), [0.5, 0.25, 0.5])

    def test_the_gone_count_names_what_replaced_it(self):
        import somnav_ipc

        with self.assertRaises(AttributeError) as caught:
            somnav_ipc.N_SENSORS
        self.assertIn("frame.readings()", str(caught.exception))


class Bytes(unittest.TestCase):
    def test_a_frame_round_trips_through_its_bytes_at_the_rust_offsets(self):
        f = SensorFrame(step=7, stamp_ns=1, body=BodyKind.SIM, robot=2, collided=Flag.YES)
        f.sensors = 3
        f.ranges[1] = 0.5
        b = bytes(f)
        # step 0..8, stamp_ns, body, robot 20..24, collided 24..28, sensors 28..32, ranges
        # 32..64, raw, pose; 96 bytes.
        self.assertEqual(len(b), 96)
        self.assertEqual(int.from_bytes(b[0:8], "little"), 7)
        self.assertEqual(int.from_bytes(b[20:24], "little"), 2)
        self.assertEqual(int.from_bytes(b[24:28], "little"), 1)
        self.assertEqual(int.from_bytes(b[28:32], "little"), 3)
        self.assertEqual(ctypes.c_float.from_buffer_copy(b[36:40]).value, 0.5)
        self.assertEqual(SensorFrame.from_buffer_copy(b).ranges[1], 0.5)
        self.assertEqual(ActionMsg.type_name(), "somnav::ActionMsg@13")


if __name__ == "__main__":
    unittest.main()
