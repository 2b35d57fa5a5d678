"""Launches genmapping_node with the shipped parameters.

    ros2 launch genmapping_node genmapping.launch.py rviz:=true      # installed with colcon
    ros2 launch launch_scripts/genmapping.launch.py                  # from the source tree
    ros2 launch genmapping_node genmapping.launch.py params_file:=my.yaml gps_topic:=/ublox/fix

Every parameter is in params/genmapping.yaml (table in params/README.md); remaps rename the
inputs without editing it. The params file and the rviz config are the package's installed
copies (<prefix>/share/genmapping_node/params/genmapping.yaml and
<prefix>/share/genmapping_node/genmapping.rviz, found through the ament index) when
genmapping_node is installed, else the source tree's.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "genmapping_node"
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def package_share():
    """The package's share directory from the ament index, or None when it is not installed."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return get_package_share_directory(PACKAGE)
    except (PackageNotFoundError, OSError):
        # OSError: AMENT_PREFIX_PATH is not set.
        return None


def shipped_file(installed, source):
    """<share>/genmapping_node/<installed> if the installed package has it, else <ROOT>/<source>."""
    share = package_share()
    if share is not None:
        path = os.path.join(share, *installed)
        if os.path.isfile(path):
            return path
    return os.path.join(ROOT, *source)


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    gps_topic = LaunchConfiguration("gps_topic")
    namespace = LaunchConfiguration("namespace")
    use_sim_time = LaunchConfiguration("use_sim_time")
    params = ("params", "genmapping.yaml")
    rviz_config = shipped_file(("genmapping.rviz",), ("launch_scripts", "genmapping.rviz"))
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file",
                default_value=shipped_file(params, params),
                description="ROS 2 params file of the node",
            ),
            DeclareLaunchArgument(
                "gps_topic", default_value="/gps/fix", description="NavSatFix input topic"
            ),
            DeclareLaunchArgument("namespace", default_value="", description="node namespace"),
            DeclareLaunchArgument(
                "use_sim_time", default_value="false", description="follow /clock (bag replay)"
            ),
            DeclareLaunchArgument("rviz", default_value="false", description="also start rviz2"),
            Node(
                package="genmapping_node",
                executable="genmapping_node",
                name="genmapping_node",
                namespace=namespace,
                output="screen",
                parameters=[params_file, {"use_sim_time": use_sim_time}],
                remappings=[("/gps/fix", gps_topic)],
            ),
            Node(
                package="rviz2",
                executable="rviz2",
                name="rviz2",
                arguments=["-d", rviz_config],
                parameters=[{"use_sim_time": use_sim_time}],
                condition=IfCondition(LaunchConfiguration("rviz")),
            ),
        ]
    )
