"""Experiments from YAML, and the studies made of many of them.

* :mod:`~vservo.experiments.config`, :mod:`~vservo.experiments.experiment`,
  :mod:`~vservo.experiments.priors` — validated YAML to a runnable experiment;
* :mod:`~vservo.experiments.compare`, :mod:`~vservo.experiments.sweep`,
  :mod:`~vservo.experiments.cluster` — comparisons, parameter sweeps, their Dask client;
* :mod:`~vservo.experiments.robustness` — the 1e-6 perturbation check of a scenario;
* :mod:`~vservo.experiments.stability` — an experiment's step-size checks (RK4's limit, a
  stiff adaptive run's hint);
* :mod:`~vservo.experiments.output`, :mod:`~vservo.experiments.starter` — result folders and a
  starter config for any arm.

What made a result (:mod:`vservo.provenance`) and where the shipped configs and robots live
(:mod:`vservo.shipped`) are bottom-layer modules beside :mod:`vservo.errors`: the model and the
simulation use them too.
"""
