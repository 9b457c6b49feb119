"""Package list: everything under src/ plus the shipped configs and networks (pyproject.toml)."""

from setuptools import find_packages, setup

setup(packages=[*find_packages("src"), "rotorwind.conf", "rotorwind.checkpoints"])
