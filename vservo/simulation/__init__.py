"""Running a cascade: the one simulator and what it is made of.

* :mod:`~vservo.simulation.runner` — :class:`~vservo.simulation.runner.CascadeRunner`, the
  cascade's one evaluation on a continuous or sampled-data clock;
* :mod:`~vservo.simulation.sensors`, :mod:`~vservo.simulation.sensing` — what the runner
  measures (sphere or image points, ideal or framed and noisy) and the actuator;
* :mod:`~vservo.simulation.sampled`, :mod:`~vservo.simulation.digital` — the sampled-data
  event loop and the digital controller a robot would run;
* :mod:`~vservo.simulation.integrators`, :mod:`~vservo.simulation.compiled` — RK4 and the
  adaptive Runge-Kutta, and the compiled right-hand side;
* :mod:`~vservo.simulation.recording`, :mod:`~vservo.simulation.results`,
  :mod:`~vservo.simulation.metrics` — what a run keeps and its summary (the step-size checks
  of an experiment are :mod:`vservo.experiments.stability`).
"""
