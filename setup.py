"""ament_python package sommer_twin (colcon build / pip install -e . both work)."""
import importlib.util
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = "sommer_twin"


def _interface():
    """sommer_twin/interface/topics.py (standard library only): the executables are listed there."""
    path = Path(__file__).resolve().parent / package_name / "interface" / "topics.py"
    spec = importlib.util.spec_from_file_location("_sommer_twin_topics", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while it loads
    spec.loader.exec_module(module)
    return module

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, f"{package_name}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
        (f"share/{package_name}/launch", glob("launch/*.launch.py") + glob("launch/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "numba", "PyYAML", "matplotlib"],
    zip_safe=True,
    maintainer="sommer_twin developers",
    maintainer_email="sommer-twin@example.com",
    description="Digital twin of non-ideally driven rotors (Sommerfeld effect of three kinds)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": _interface().console_scripts(),
    },
)
