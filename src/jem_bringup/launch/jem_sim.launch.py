"""The scenario graph on a full ROS 2 install: plant, controller and recorder.

    ros2 launch jem_bringup jem_sim.launch.py scenario:=params/scenarios/sim4.yaml bag:=bags/sim4

(default scenario: ``sim4_auto.yaml`` installed in the package's share folder).

Every node gets the same scenario params file (one section per node), the plant
runs in lockstep and waits for the controller and the recorder. The launch
ends when the plant reaches its end time or the controller exits (3 on a
divergence), and the other nodes then receive SIGINT. ``jem_sim run`` does the
same from a virtual environment and writes ``summary.json`` as well.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_scenario = os.path.join(
        get_package_share_directory("jem_bringup"), "params", "scenarios", "sim4_auto.yaml"
    )
    scenario = LaunchConfiguration("scenario")
    bag = LaunchConfiguration("bag")

    recorder = Node(
        package="jem_msgs_py",
        executable="jem_recorder",
        name="jem_recorder",
        namespace="jem",
        parameters=[scenario, {"output": bag, "overwrite": True}],
        output="screen",
    )
    controller = Node(
        package="jem_controller",
        executable="jem_controller",
        name="jem_controller",
        namespace="jem",
        parameters=[scenario, {"wait_for_subscribers": 1}],
        output="screen",
    )
    plant = Node(
        package="jem_dynamics_sim",
        executable="jem_plant",
        name="jem_plant",
        namespace="jem",
        parameters=[
            scenario,
            {
                "mode": "lockstep",
                "lockstep_min_subscribers": 2,
                "lockstep_min_clock_subscribers": 1,
            },
        ],
        output="screen",
    )
    # The run is over when the plant stops (end time) or the controller stops (divergence).
    end_of_run = [
        RegisterEventHandler(
            OnProcessExit(target_action=node, on_exit=[EmitEvent(event=Shutdown(reason=why))])
        )
        for node, why in ((plant, "plant reached its end time"), (controller, "controller exited"))
    ]
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "scenario", default_value=default_scenario, description="scenario params file"
            ),
            DeclareLaunchArgument(
                "bag", default_value="bags/jem_sim", description="bag folder to record into"
            ),
            recorder,
            controller,
            plant,
            *end_of_run,
        ]
    )
