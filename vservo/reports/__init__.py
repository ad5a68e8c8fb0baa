"""What vservo prints and draws about runs and itself: plots, the experiment overview, the
catalog behind ``vservo list``, and ``vservo bench``."""
