#!/usr/bin/env python3
"""rostest node of sim_train.test: wait for the training run to finish, check its run folder.

The trainer (gate_td3/train.py) writes summary.json last, after the final checkpoint; the other
artifacts are config.yaml, progress.csv, checkpoint.pt, actor.pt, actor.tflite + actor.json and
learning_curve.png. Waits use wall time (/use_sim_time is true).
"""
import csv
import json
import os
import shutil
import sys
import time
import unittest

import rospy
import rostest
import yaml

ARTIFACTS = ("config.yaml", "progress.csv", "checkpoint.pt", "actor.pt", "actor.tflite",
             "actor.json", "learning_curve.png", "summary.json")


class TestSimTrain(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_sim_train", disable_signals=True)
        cls.run_dir = rospy.get_param("~run_dir")
        cls.steps = int(rospy.get_param("~steps"))
        cls.num_envs = int(rospy.get_param("~num_envs", 1))  # sim_train.launch drones:=N
        timeout = float(rospy.get_param("~timeout", 100.0))
        summary = os.path.join(cls.run_dir, "summary.json")
        deadline = time.monotonic() + timeout
        while not os.path.exists(summary) and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(0.2)  # summary.json is written in one go; let the file close

    @classmethod
    def tearDownClass(cls):
        if cls.run_dir and os.path.basename(cls.run_dir).startswith("gate_sim_train_test_"):
            shutil.rmtree(cls.run_dir, ignore_errors=True)
            latest = os.path.join(os.path.dirname(cls.run_dir), "latest")
            if os.path.islink(latest) and not os.path.exists(latest):
                os.remove(latest)

    def test_1_artifacts_exist(self):
        self.assertTrue(os.path.isdir(self.run_dir), "no run folder %s" % self.run_dir)
        missing = [a for a in ARTIFACTS if not os.path.isfile(os.path.join(self.run_dir, a))]
        self.assertEqual(missing, [], "missing in %s: %s (present: %s)" % (
            self.run_dir, missing, sorted(os.listdir(self.run_dir))))
        for a in ARTIFACTS:
            self.assertGreater(os.path.getsize(os.path.join(self.run_dir, a)), 0, a)

    def test_2_config_says_ros_backend(self):
        with open(os.path.join(self.run_dir, "config.yaml")) as f:
            doc = yaml.safe_load(f)
        self.assertEqual(doc["backend"], "ros")
        self.assertEqual(doc["train"]["num_envs"], self.num_envs)
        self.assertTrue(doc["train"]["stochastic"])
        self.assertEqual(doc["train"]["seed"], 3)

    def test_3_progress_and_summary(self):
        with open(os.path.join(self.run_dir, "progress.csv")) as f:
            rows = list(csv.DictReader(f))
        self.assertGreaterEqual(len(rows), 1)
        self.assertGreaterEqual(int(float(rows[-1]["steps"])), self.steps)
        self.assertGreater(float(rows[-1]["steps_per_s"]), 0.0)
        with open(os.path.join(self.run_dir, "summary.json")) as f:
            summary = json.load(f)
        self.assertGreaterEqual(summary["steps"], self.steps)
        with open(os.path.join(self.run_dir, "actor.json")) as f:
            meta = json.load(f)
        # the exported actor records the run it came from: trained through the ROS bridge
        self.assertEqual(meta["training_config"]["backend"], "ros")
        self.assertEqual(meta["training_config"]["seed"], 3)
        self.assertGreaterEqual(meta["training_config"]["steps"], 1)


if __name__ == "__main__":
    rostest.rosrun("gate_bringup", "test_sim_train", TestSimTrain, sys.argv)
