"""The control side's kernels: reference, inverse dead-zones, controllers and their dispatch.

Every equation of :mod:`dz_control.reference`, :mod:`dz_control.inverse` and
:mod:`dz_control.controllers` as a scalar numba kernel (compiled by
:func:`dz_plant.kernels.jit.kernel`), written operation for operation as the NumPy code so that
the two agree bit for bit where the C library allows (``test/unit/test_control_kernels.py``):

* :mod:`~dz_control.kernels.reference`: the multisine / set-point sample ``(x_d, x_d', x_d'')``;
* :mod:`~dz_control.kernels.inverse`: the non-smooth and smooth inverses and their dispatch;
* :mod:`~dz_control.kernels.pd`, :mod:`~dz_control.kernels.backstepping`,
  :mod:`~dz_control.kernels.adaptive`: one sample of each control law;
* :mod:`~dz_control.kernels.control`: :func:`~dz_control.kernels.control.control_step`, one
  sample of :class:`~dz_control.config.ControlLaw` on three flat blocks;
* :mod:`~dz_control.packing` (plain Python): the blocks built from the existing objects;
* :mod:`~dz_control.kernels.npops`: the NumPy/BLAS/CPython primitives reproduced exactly.

No module here imports rclpy or the Python controllers.
"""
