"""The wheelchair_ros pipeline for a full ROS 2 installation: `ros2 launch wheelchair_ros pipeline.launch.py`.

    ros2 launch wheelchair_ros pipeline.launch.py source:=bag:/path/trial.mcap record:=out/trial
    ros2 launch wheelchair_ros pipeline.launch.py source:=qtm:192.168.1.20 record:=out/live

Starts the recorder (when `record` is given) and the marker source, plus the science nodes
named in `nodes` that are installed, with config/pipeline.yaml (or `params_file`). The pip
installation has no `ros2 launch`; use `wheelchair-ros launch pipeline` there (same nodes, same
parameters, plus restart of a node that dies).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from wheelchair_ros.launch import RAW_MARKER_SUBSCRIBERS, SOURCE_WAIT_TIMEOUT, graph_requirements

EXECUTABLES = {
    "recorder": "wheelchair-recorder",
    "marker_source": "wheelchair-marker-source",
    "filter_projection": "wheelchair-filter-projection",
    "kinematics": "wheelchair-kinematics",
    "stroke_solver": "wheelchair-stroke-solver",
}


def _nodes(context):
    source = LaunchConfiguration("source").perform(context)
    record = LaunchConfiguration("record").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context)
    namespace = LaunchConfiguration("namespace").perform(context)
    wanted = [n for n in LaunchConfiguration("nodes").perform(context).split(",") if n]
    actions = []
    if record:
        actions.append(Node(package="wheelchair_ros", executable=EXECUTABLES["recorder"], name="recorder",
                            namespace=namespace, output="screen", respawn=True, respawn_delay=0.5,
                            parameters=[params_file, {"output": record}]))
    for name in wanted:
        actions.append(Node(package="wheelchair_ros", executable=EXECUTABLES[name], name=name,
                            namespace=namespace, output="screen", respawn=True, respawn_delay=0.5,
                            parameters=[params_file]))
    live = source.split(":", 1)[0] in ("qtm", "mocap4r2")
    source_params = {"source": source}
    names = (["recorder"] if record else []) + wanted + ["marker_source"]
    if not live:
        # a bag/file source streams only when the recorder and the downstream nodes have subscribed
        source_params["wait_for_subscribers"] = sum(n in RAW_MARKER_SUBSCRIBERS for n in names)
        if graph_requirements(names):
            source_params["wait_for_graph"] = graph_requirements(names)
        source_params["wait_timeout"] = SOURCE_WAIT_TIMEOUT
    actions.append(Node(package="wheelchair_ros", executable=EXECUTABLES["marker_source"], name="marker_source",
                        namespace=namespace, output="screen", respawn=live,
                        parameters=[params_file, source_params]))
    return actions


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("wheelchair_ros"), "config", "pipeline.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("source", description="bag:FILE | file:TRIAL | qtm:HOST[:PORT] | mocap4r2:TOPIC"),
        DeclareLaunchArgument("record", default_value="", description="bag directory to record into (empty: none)"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="ROS parameters of the nodes"),
        DeclareLaunchArgument("namespace", default_value="/wheelchair", description="namespace of every node"),
        DeclareLaunchArgument("nodes", default_value="",
                              description="comma-separated science nodes to add (filter_projection,kinematics,...)"),
        OpaqueFunction(function=_nodes),
    ])
