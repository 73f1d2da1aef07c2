"""ament_python package sommer_twin (colcon build / pip install -e . both work)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "sommer_twin"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, f"{package_name}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "numba", "PyYAML", "matplotlib"],
    zip_safe=True,
    maintainer="sommer_twin developers",
    maintainer_email="sommer-twin@example.com",
    description="Digital twin of non-ideally driven rotors (Sommerfeld effect of three kinds)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sommer-twin = sommer_twin.cli:main",
            "motor_node = sommer_twin.nodes.motor_node:main",
            "rotor_node = sommer_twin.nodes.rotor_node:main",
            "clock_node = sommer_twin.nodes.clock_node:main",
            "recorder = sommer_twin.nodes.recorder_node:main",
            "rerun_bridge = sommer_twin.nodes.rerun_bridge_node:main",
        ],
    },
)
