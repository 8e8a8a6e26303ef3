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

"""Start ``suture_perception_node`` with the package's parameter file and topic remappings.

    ros2 launch suture_perception suture_perception.launch.py \
        left_image:=/stereo/left/image_raw right_image:=/stereo/right/image_raw \
        left_info:=/stereo/left/camera_info right_info:=/stereo/right/camera_info \
        clicks:=/clicked_pixel params_file:=/path/to/my_params.yaml

Every topic argument defaults to the node's own (relative) name, so without arguments the
node subscribes ``<namespace>/left/image_raw`` etc. ``params_file`` defaults to the
installed ``config/params.yaml`` (keyed ``/**``, so it applies under any namespace);
``tracking:=true|false`` overrides ``node.tracking`` only when given, else the file's value holds.
``console:=true`` also starts the operator console (``suture_perception_console``, on
http://127.0.0.1:8088/) on the same image and click topics.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "suture_perception"

#: launch argument -> (the node's topic name, description)
TOPICS = {
    "left_image": ("left/image_raw", "left camera image (sensor_msgs/Image)"),
    "right_image": ("right/image_raw", "right camera image (sensor_msgs/Image)"),
    "left_info": ("left/camera_info", "left camera calibration (sensor_msgs/CameraInfo)"),
    "right_info": ("right/camera_info", "right camera calibration (sensor_msgs/CameraInfo)"),
    "clicks": ("clicks", "operator clicks in the left image (geometry_msgs/PointStamped): tip, then grasp"),
}


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "params.yaml"]),
            description="ROS 2 parameter file (/**: ros__parameters: ...)"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        DeclareLaunchArgument("tracking", default_value="",
                              description="true|false: override node.tracking (keep detecting on every new "
                                          "stereo pair); empty: the parameter file's value"),
        DeclareLaunchArgument("log_level", default_value="info", description="ROS log level"),
        DeclareLaunchArgument("console", default_value="false",
                              description="true: also start the operator console in the browser"),
    ]
    arguments += [DeclareLaunchArgument(arg, default_value=topic, description=text)
                  for arg, (topic, text) in TOPICS.items()]
    console = Node(
        package=PACKAGE,
        executable="suture_perception_console",
        name="suture_perception_console",
        namespace=LaunchConfiguration("namespace"),
        parameters=[LaunchConfiguration("params_file")],
        remappings=[(TOPICS[arg][0], LaunchConfiguration(arg)) for arg in ("left_image", "right_image", "clicks")],
        output="screen",
        condition=IfCondition(LaunchConfiguration("console")),
    )
    return LaunchDescription(arguments + [OpaqueFunction(function=_node), console])


def _node(context) -> list:
    """The node action, with a ``node.tracking`` override only when the ``tracking`` argument is set."""
    parameters = [LaunchConfiguration("params_file")]
    tracking = context.launch_configurations.get("tracking", "").strip().lower()
    if tracking:
        if tracking not in ("true", "false"):
            raise ValueError(f"tracking:={tracking!r}: expected true or false")
        parameters.append({"node.tracking": tracking == "true"})
    return [Node(
        package=PACKAGE,
        executable="suture_perception_node",
        name="suture_perception",
        namespace=LaunchConfiguration("namespace"),
        parameters=parameters,
        remappings=[(topic, LaunchConfiguration(arg)) for arg, (topic, _) in TOPICS.items()],
        ros_arguments=["--log-level", LaunchConfiguration("log_level")],
        output="screen",
        emulate_tty=True,
    )]
