"""sommer_twin: a ROS 2 digital twin of non-ideally driven rotors (Sommerfeld effect).

Layout (read it as the architecture):

* :mod:`sommer_twin.physics` -- element models and compiled stepping kernels (no ROS).
* :mod:`sommer_twin.simulation` -- scenarios, input profiles, transients, thresholds.
* :mod:`sommer_twin.reproduce` -- the chapter reproduction report.
* :mod:`sommer_twin.cli` -- the ``sommer-twin`` command.
"""
__version__ = "0.1.0"
