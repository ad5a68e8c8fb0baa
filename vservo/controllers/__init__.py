"""Controllers: the kinematic-loop and dynamic-loop plugin interfaces and built-ins."""
