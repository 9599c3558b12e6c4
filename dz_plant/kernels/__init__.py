"""The plant's compiled equations (numba kernels), one function per equation.

* :mod:`~dz_plant.kernels.jit`: the ``@kernel`` decorator (cached, keyed to the sources);
* :mod:`~dz_plant.kernels.deadzone`, :mod:`~dz_plant.kernels.sensors`: dead-zone, DAC, encoder;
* :mod:`~dz_plant.kernels.pmsm`, :mod:`~dz_plant.kernels.pendulum`,
  :mod:`~dz_plant.kernels.delay`: the models; :mod:`~dz_plant.kernels.dynamics`: their dispatch;
* :mod:`~dz_plant.kernels.integrator`: RK4 and the delay history;
* :mod:`~dz_plant.kernels.plant`: one sample of the plant.
"""
