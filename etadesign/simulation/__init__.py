"""The simulation driver and its parts, one job a module.

* :mod:`~etadesign.simulation.driver`: :func:`~etadesign.simulation.driver.run_segments`,
  the one driver (event segmentation, events as data, the checks, the result);
* :mod:`~etadesign.simulation.segments`: the segment integrators and their protocol
  (python-control, the compiled engine's LSODA/BDF and fixed-step methods, Euler-Maruyama);
* :mod:`~etadesign.simulation.delays`: the method of steps for exact delays (its history);
* :mod:`~etadesign.simulation.checks`: the stability verdict, the divergence and network
  checks, the operating bounds;
* :mod:`~etadesign.simulation.outputs`: the output rates and the exact CF and mu;
* :mod:`~etadesign.simulation.result`: :class:`~etadesign.simulation.result.SimulationResult`
  and the output grid, bounds, errors and warnings.

The user-facing functions are :func:`etadesign.simulate.simulate`,
:func:`etadesign.studies.simulate_delayed` and
:func:`etadesign.studies.noise.simulate_load_noise`; :mod:`etadesign.simulate` also holds
every public name it held before the driver moved here.
"""
