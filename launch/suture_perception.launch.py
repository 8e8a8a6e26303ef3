"""Start ``suture_perception_node`` with the package's parameter file and topic remappings.

    ros2 launch suture_perception suture_perception.launch.py \
        left_image:=/stereo/left/image_raw right_image:=/stereo/right/image_raw \
        left_info:=/stereo/left/camera_info right_info:=/stereo/right/camera_info \
        clicks:=/clicked_pixel params_file:=/path/to/my_params.yaml

Every topic argument defaults to the node's own (relative) name, so without arguments the
node subscribes ``<namespace>/left/image_raw`` etc. ``params_file`` defaults to the
installed ``config/params.yaml``; ``tracking`` overrides ``node.tracking``.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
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
            description="ROS 2 parameter file (suture_perception: ros__parameters: ...)"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        DeclareLaunchArgument("tracking", default_value="false",
                              description="keep detecting on every new stereo pair (node.tracking)"),
        DeclareLaunchArgument("log_level", default_value="info", description="ROS log level"),
    ]
    arguments += [DeclareLaunchArgument(arg, default_value=topic, description=text)
                  for arg, (topic, text) in TOPICS.items()]
    node = Node(
        package=PACKAGE,
        executable="suture_perception_node",
        name="suture_perception",
        namespace=LaunchConfiguration("namespace"),
        parameters=[LaunchConfiguration("params_file"),
                    {"node.tracking": ParameterValue(LaunchConfiguration("tracking"), value_type=bool)}],
        remappings=[(topic, LaunchConfiguration(arg)) for arg, (topic, _) in TOPICS.items()],
        ros_arguments=["--log-level", LaunchConfiguration("log_level")],
        output="screen",
        emulate_tty=True,
    )
    return LaunchDescription(arguments + [node])
