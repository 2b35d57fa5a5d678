"""Launches genmapping_node with the shipped parameters.

    ros2 launch launch_scripts/genmapping.launch.py
    ros2 launch launch_scripts/genmapping.launch.py params_file:=my.yaml gps_topic:=/ublox/fix rviz:=true

Every parameter is in params/genmapping.yaml (table in params/README.md); remaps rename the
inputs without editing it.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    gps_topic = LaunchConfiguration("gps_topic")
    namespace = LaunchConfiguration("namespace")
    use_sim_time = LaunchConfiguration("use_sim_time")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file",
                default_value=os.path.join(ROOT, "params", "genmapping.yaml"),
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
                arguments=["-d", os.path.join(HERE, "genmapping.rviz")],
                parameters=[{"use_sim_time": use_sim_time}],
                condition=IfCondition(LaunchConfiguration("rviz")),
            ),
        ]
    )
