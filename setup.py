"""The one thing pyproject.toml cannot yet say stably: the optional C extension.

``vservo._kernels`` (vservo/_kernels.c and vservo/_rigid_body.c, plain C on the Python API)
holds the compiled kernels of the built-in controllers. It is optional: without a C compiler
the install still succeeds and the Python references run (vservo/kernels.py).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "vservo._kernels",
            sources=["vservo/_kernels.c", "vservo/_rigid_body.c"],
            optional=True,
            extra_compile_args=["-O2", "-ffp-contract=off"],  # no fused multiply-adds: the same bits everywhere
        )
    ]
)
