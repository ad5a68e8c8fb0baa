"""URDF models shipped with vservo; installed as the package ``vservo.robots``."""
