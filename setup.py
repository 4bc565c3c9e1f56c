"""Build script of wheelchair_ros (ament_python): metadata lives in setup.cfg."""

from glob import glob

from setuptools import setup

PACKAGE = "wheelchair_ros"

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*")),
        (f"share/{PACKAGE}/bags", glob("bags/*.mcap")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
)
