"""Experiments from YAML, and the studies made of many of them.

* :mod:`~vservo.experiments.config`, :mod:`~vservo.experiments.experiment`,
  :mod:`~vservo.experiments.priors` — validated YAML to a runnable experiment;
* :mod:`~vservo.experiments.compare`, :mod:`~vservo.experiments.sweep`,
  :mod:`~vservo.experiments.cluster` — comparisons, parameter sweeps, their Dask client;
* :mod:`~vservo.experiments.robustness` — the 1e-6 perturbation check of a scenario;
* :mod:`~vservo.experiments.output`, :mod:`~vservo.experiments.provenance`,
  :mod:`~vservo.experiments.shipped`, :mod:`~vservo.experiments.starter` — result folders,
  what made a result, the shipped configs and robots, a starter config for any arm.
"""
