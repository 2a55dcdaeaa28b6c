import os
from glob import glob

from setuptools import setup

package_name = 'q1_color_follower'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        # The ament index marker: how `ros2 run` / `ros2 launch` find the package.
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The article's added line: install the launch files.
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
        # The parameters file the launch file hands to both nodes (lesson 8).
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Q1 Vision-Control Lab',
    maintainer_email='q1course@example.org',
    description='The Q1 colour follower: color_detector and simple_controller',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'color_detector = q1_color_follower.color_detector:main',
            'simple_controller = q1_color_follower.simple_controller:main',
        ],
    },
)
