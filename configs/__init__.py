"""Experiment configs shipped with vservo; installed as the package ``vservo.configs``."""
