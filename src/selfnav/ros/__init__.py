"""ROS 2 adapters.

ROS-free, tested without a ROS install: ``navigator`` (the robot-side loop),
``laserscan`` and ``heading`` (messages in), ``messages`` (messages built with the
``rosbags`` library), ``bag`` (rosbag2 export and import), ``base`` (the simulated
robot driven by velocities), ``params`` (the nodes' parameters). Message handling
works on any object with the ROS message's attribute names (rclpy's or rosbags').

The rclpy layer, imported only by the entry points: ``graph`` (what the nodes share:
QoS, stamps, parameters, shutdown), ``node`` (``selfnav-ros``), ``sim_node``
(``selfnav-ros-sim``), ``record`` (``selfnav-ros-record``).
"""
