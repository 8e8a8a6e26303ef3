# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The product's entry points on a workstation: the user's DDS settings reach rclpy as given,
and the parameter file applies under any namespace."""
import argparse
import os

import pytest

from suture_perception.ros import node, ros_env
from suture_perception.ros import replay as replay_cli
from suture_perception.params import config_path

#: what a workstation user may have set; none of it may be changed by the entry points
USER_DDS = {
    "ROS_DOMAIN_ID": "42",
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
    "ROS_STATIC_PEERS": "peer-a.invalid;peer-b.invalid",
    "ROS_DISCOVERY_SERVER": "discovery.invalid:11811",
    "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
    "FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/user/fastdds.xml",
    "FASTDDS_DEFAULT_PROFILES_FILE": "/etc/user/fastdds.xml",
}


class _Stop(Exception):
    pass


def _user_env(monkeypatch):
    for key in USER_DDS:
        monkeypatch.delenv(key, raising=False)
    for key, value in USER_DDS.items():
        monkeypatch.setenv(key, value)


def _recorder(seen: dict):
    """A stand-in for rclpy.init / replay.replay: records the DDS environment, then stops."""
    def record(*args, **kwargs):
        seen.update({k: os.environ.get(k) for k in USER_DDS})
        raise _Stop("stopped before any DDS traffic")
    return record


def _run_replay_cli(monkeypatch, argv: list[str]) -> None:
    monkeypatch.setattr(replay_cli, "_playable_info", lambda path, offset: argparse.Namespace(message_count=1))
    parser = argparse.ArgumentParser()
    replay_cli.add_arguments(parser)
    with pytest.raises(_Stop):
        replay_cli.run(parser.parse_args(argv))


def test_node_main_hands_the_users_dds_environment_to_rclpy(monkeypatch):
    _user_env(monkeypatch)
    seen = {}
    monkeypatch.setattr(node.rclpy, "init", _recorder(seen))
    assert node.main([]) == 2  # the stand-in's exception: one error line, exit 2
    assert seen == USER_DDS


def test_replay_cli_hands_the_users_dds_environment_to_rclpy(monkeypatch, tmp_path):
    _user_env(monkeypatch)
    seen = {}
    monkeypatch.setattr(replay_cli, "replay", _recorder(seen))
    _run_replay_cli(monkeypatch, [str(tmp_path)])
    assert seen == USER_DDS


def test_replay_domain_id_argument_sets_only_the_domain(monkeypatch, tmp_path):
    _user_env(monkeypatch)
    seen = {}
    monkeypatch.setattr(replay_cli, "replay", _recorder(seen))
    _run_replay_cli(monkeypatch, [str(tmp_path), "--domain-id", "7"])
    assert seen == {**USER_DDS, "ROS_DOMAIN_ID": "7"}


def test_params_file_applies_under_a_namespace(tmp_path):
    """The shipped file's layout (keyed ``/**``) reaches the node when it runs in a namespace."""
    import rclpy

    text = config_path("params.yaml").read_text()
    assert "\n      eta_2: 25\n" in text  # the default this test changes
    custom = tmp_path / "params.yaml"
    custom.write_text(text.replace("\n      eta_2: 25\n", "\n      eta_2: 40\n"))
    ros_env.apply()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(custom)])
    try:
        n = node.SuturePerceptionNode(context=ctx, namespace="/stereo")
        try:
            assert n.get_fully_qualified_name() == "/stereo/suture_perception"
            assert n.get_parameter("keypoints.eta_2").value == 40
        finally:
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
