"""The plant's ROS 2 layer: the plant node, the QoS and stamp helpers, the parameter-schema node.

Everything here imports rclpy; the plant core (:mod:`dz_plant`) does not.
"""
