"""ros2 launch csom_mapper csom_launch.py [world:=W] [seed:=0] [real_time_factor:=1] [record:=DIR]
    [view:=true] [view_port:=8765]

For full ROS 2 installs; on a pip install of ROS 2 (no `launch` package) use `csom launch`.
Starts the simulated debris world and the CSOM mapper with the parameters in config/. Both
respawn after 2 s when they die (the mapper resumes from its autosaved map_file), as
`csom launch --respawn` does on a pip install. `view:=true` also runs `csom view` (the live
map in a browser, on 127.0.0.1:view_port), as `csom launch --view` does.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    share = get_package_share_directory('csom_mapper')
    world = LaunchConfiguration('world')
    record = LaunchConfiguration('record')
    view = LaunchConfiguration('view')
    return LaunchDescription([
        DeclareLaunchArgument('world', default_value=os.path.join(share, 'config', 'worlds',
                                                                  'paper.yaml')),
        DeclareLaunchArgument('seed', default_value='0'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0'),
        DeclareLaunchArgument('record', default_value='',
                              description='folder to record a rosbag2 bag into (empty: none)'),
        DeclareLaunchArgument('view', default_value='false',
                              description='serve the live map to a browser (csom view)'),
        DeclareLaunchArgument('view_port', default_value='8765',
                              description="csom view's port on 127.0.0.1"),
        Node(package='csom_mapper', executable='sim_node', name='sim_node', output='screen',
             parameters=[os.path.join(share, 'config', 'sim.yaml'),
                         {'world_file': world,
                          'seed': LaunchConfiguration('seed'),
                          'real_time_factor': LaunchConfiguration('real_time_factor'),
                          'use_sim_time': False}],
             respawn=True, respawn_delay=2.0),
        Node(package='csom_mapper', executable='mapper_node', name='mapper_node', output='screen',
             parameters=[os.path.join(share, 'config', 'mapper.yaml'),
                         {'use_sim_time': True, 'publish_tf': True}],
             respawn=True, respawn_delay=2.0),
        ExecuteProcess(
            cmd=['ros2', 'run', 'csom_mapper', 'bag_record', '--all', '-o', record],
            output='screen',
            condition=IfCondition(PythonExpression(["'", record, "' != ''"]))),
        ExecuteProcess(
            cmd=['ros2', 'run', 'csom_mapper', 'csom', 'view', '--port',
                 LaunchConfiguration('view_port')],
            output='screen', condition=IfCondition(view)),
    ])
