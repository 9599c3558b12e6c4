"""``dz-run reproduce [--out DIR]``: the three papers' experiments, one command, one report.

Runs every experiment of the papers in lockstep through the real nodes (plant + controller in
one process, :func:`dz_control.ros.compose.run_scenario`), records each run to a rosbag2/MCAP
bag, reads the bags back with :mod:`dz_control.analysis` and writes ``DIR/REPORT.md`` (our
tables next to the published ones, the choices made where a paper is silent, figures,
verdicts), ``DIR/results.json`` and the PNG figures (:func:`dz_control.plots.plot_runs`)
beside them:

* paper 000, Tables 1 and 2: PD with gravity compensation vs PDDZ on the cart and the Furuta
  pendulum, printed gains, 10 s, RMSE (eq. 27) of ``e12`` and of ``u``;
* paper 001, examples 1 and 2: the backstepping stabilizer with the time-varying dead-zone;
* paper 002: C1-C4 on the PMSM, and C4 with the dead-zone identified on the blocked rotor by
  the identification node (:func:`dz_control.ros.commission.identify_deadzone`);
* robustness: C2, C4 and PDDZ on both pendulums with the inverse's dead-zone estimates off by
  -20 %..+20 %, offline with the batch engine (:mod:`dz_control.batch`, the same core
  functions as the nodes; its nominal point is checked against the lockstep run).

The bags go to ``--bags`` (default ``bags/reproduce-<UTC>/``, not committed); ``DIR`` keeps the
report, ``results.json`` and the figures. Every figure in ``results.json`` is deterministic
(lockstep runs, seeded draws): a second run gives the same numbers, which
``test/integration/test_reproduce.py`` checks against the committed copy.

What is computed where the papers are vague (each stated in the report):

* RMSE of eq. 27 on the sample grid (the controller's ``error`` and ``effort_desired``, u before
  the inverse, from ``controller/analysis`` of the bag); PMSM ``rmse``/``max_error`` likewise,
  ``tv_command`` and ``chattering`` of the sent voltage (``drive/command``), as
  :func:`dz_control.analysis.compute_metrics` defines them.
* Paper 001 norms: ``||(x1..xn)||_2`` of the recorded ``joint_states`` (the unmeasured ``eta``
  is internal to the plant and not published); ``eta`` and the full-state norm come from the
  offline closed loop of the same scenario, whose ``x`` matches the bag's.

Modules, each with one concern (this package file imports none of them, so that the spawned
worker of the robustness sweep, which imports :mod:`.robustness`, never pulls in rclpy):

* :mod:`.cases`: the experiments (:class:`~.cases.Case`, :data:`~.cases.CASES`) and the
  published numbers;
* :mod:`.measures`: the figures of one recorded run;
* :mod:`.lockstep`: one case run through the nodes and recorded (rclpy);
* :mod:`.robustness`: the offline work (batch engine, no rclpy): robustness sweep, paper 001
  ``eta``;
* :mod:`.markdown`, :mod:`.sections`, :mod:`.pmsm_section`, :mod:`.robust_section`,
  :mod:`.report`: the report's text;
* :mod:`.figures`: the PNG figures;
* :mod:`.cli`: the orchestration and the command line (``dz-run reproduce``).
"""
