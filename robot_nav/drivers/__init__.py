"""Real-robot drivers beside the simulator, behind the `Robot` interface: ROS 2 over Cyclone DDS.

    from robot_nav.drivers.ros2_robot import Ros2Config, Ros2Robot      # needs robot_nav[ros2]
    from robot_nav.drivers.serve_sim import ServeConfig, SimServer      # the simulator as a ROS 2 robot

Layer: above robot and sim, below harness. Modules here import `cyclonedds` (the optional extra
`robot_nav[ros2]`); a missing package is a ConfigError that says how to install it. Docs: docs/ros2.md.
"""
