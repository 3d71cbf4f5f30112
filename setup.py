"""Package list: setuptools' discovery of ``ptczd_cosim*`` plus ``ptczd_cosim.models``, the
top-level ``models/`` folder shipped as package data (see pyproject.toml)."""

from setuptools import find_packages, setup

setup(packages=[*find_packages(include=["ptczd_cosim*"]), "ptczd_cosim.models",
                "ptczd_cosim.models.sweeps", "ptczd_cosim.models.dds"])
