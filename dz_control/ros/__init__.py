"""The control side's ROS 2 layer: controller, identification, recorder and fault-injector nodes,
the direct-take spinner, node composition for ``dz-run``, and bag replay.

Everything here may import rclpy; the control core (:mod:`dz_control`) does not.
"""
