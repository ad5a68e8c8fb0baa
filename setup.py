"""The one thing pyproject.toml cannot yet say stably: the optional C extension.

``vservo._kernels`` (vservo/_kernels.c, vservo/_rigid_body.c, vservo/_mounts.c and
vservo/_point_ibvs.c, plain C on the Python API, sharing the limits and buffer checks of
vservo/_kernels.h) holds the compiled kernels of the built-in controllers, camera and mounts.
It is optional: without a C compiler the install still succeeds and the Python references
run (vservo/kernels.py). ``-ffp-contract=off``: no fused
multiply-adds, so the kernels give the same bits on every x86-64 build.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "vservo._kernels",
            sources=[
                "vservo/_kernels.c",
                "vservo/_rigid_body.c",
                "vservo/_mounts.c",
                "vservo/_point_ibvs.c",
            ],
            depends=["vservo/_kernels.h"],
            optional=True,
            extra_compile_args=["-O2", "-ffp-contract=off"],
        )
    ]
)
