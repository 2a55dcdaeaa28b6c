"""Start the article's two nodes with the course's parameters file.

    ros2 launch q1_color_follower color_follower.launch.py
    ros2 launch q1_color_follower color_follower.launch.py use_sim_time:=true   # with a bag

simple_controller also runs lesson 8's safety layer; a ROS 2 parameters file gives each node
only its own section, so the file's ``safety_layer`` section is passed to simple_controller as
``safety_layer.<name>`` parameters.
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('q1_color_follower'), 'config',
                          'q1_follower.yaml')
    with open(config) as handle:
        safety = yaml.safe_load(handle)['safety_layer']['ros__parameters']
    use_sim_time = LaunchConfiguration('use_sim_time')
    clock = {'use_sim_time': use_sim_time}
    return LaunchDescription([
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock (e.g. from ros2 bag play --clock)'),
        Node(
            package='q1_color_follower',
            executable='color_detector',
            name='color_detector',
            output='screen',
            parameters=[config, clock],
        ),
        Node(
            package='q1_color_follower',
            executable='simple_controller',
            name='simple_controller',
            output='screen',
            parameters=[config, {'safety_layer.' + k: v for k, v in safety.items()}, clock],
        ),
    ])
