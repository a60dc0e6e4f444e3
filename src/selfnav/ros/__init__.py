"""ROS 2 adapters. Everything here but :mod:`selfnav.ros.node` is ROS-free.

Message handling works on any object with the ROS message's attribute names
(rclpy's messages, or the ``rosbags`` library's), so it is tested without a ROS
install; ``node.py`` is the thin rclpy layer, imported only by ``selfnav-ros``.
"""
