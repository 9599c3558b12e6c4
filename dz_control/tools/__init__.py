"""Command-line tools (``dz-run``, ``dz-analyze``, ``dz-bench``): argument parsing and output on
top of the cores and the ROS layer. A tool imports no other tool, except the ``dz-run``
dispatcher (:mod:`dz_control.tools.run`), which hands ``run``, ``sweep`` and ``reproduce`` on."""
