"""Steady-state and stability analyses of the chapter's rotors, as a library.

Plain functions over explicit parameter objects (SI units); each returns a small
result dataclass with ``summary()``, ``to_dict()`` (JSON-ready) and ``plot(path)``.

* :func:`campbell_diagram`, :func:`critical_speeds` -- Section 3.1, Eq. 2, Fig. 3.
* :func:`unbalance_response` -- Section 3.1, Eq. 2, Fig. 4.
* :func:`steady_state`, :func:`command_curve`, :func:`operating_points` -- energy
  balance W_m = W_d, Section 3.2, Eq. 3-7, Figs. 5-6.
* :func:`stability` -- Floquet monodromy (Eq. 21, 27) and rotating-frame eigenvalues
  of the asymmetric shaft, Sections 5.2-6.2, Figs. 15, 16, 27, 28.
* :func:`stability_map`, :func:`stability_map_for` -- unstable region over (kappa,
  Omega*) and (kappa, xi, Omega*), Figs. 17-19, 25-26.
* :func:`ujoint_spectrum` -- Fourier coefficients of the Cardan speed ratio (Eq. 18),
  omega_n0 and the Zone A / Zone B speeds, Section 4.

The command line (``sommer-twin analyze ...``) is in :mod:`sommer_twin.cli.analyze`;
reproduction-report rows in :mod:`sommer_twin.reproduce.analyses`.
"""
import sys
import types

from .. import lazy_exports

# The analyses import scipy (~0.4 s of CPU); a lazy table keeps ``import
# sommer_twin.analyses`` -- which every ``sommer-twin`` call makes to register the
# ``analyze`` subcommand -- from paying that when no analysis runs (PEP 562).
_EXPORTS = {
    "campbell": ("CampbellResult", "CriticalSpeed", "campbell_diagram", "critical_speeds", "whirl_modes"),
    "response": ("ResponseResult", "complex_amplitudes", "dissipated_power", "unbalance_response"),
    "stability": ("StabilityResult", "floquet_growth_rate", "monodromy", "monodromy_solve_ivp",
                  "rotating_frame_valid", "rotating_growth_rate", "stability"),
    "stability_map": ("StabilityMapResult", "as_path", "critical_damping_ratio", "stability_map",
                      "stability_map_for"),
    "steady_state": ("SteadyStateResult", "command_curve", "operating_points", "steady_state"),
    "ujoint": ("UJointResult", "fourier_coefficients", "ujoint_spectrum"),
}
_MODULE_OF, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)


class _Package(types.ModuleType):
    """Keeps the eager package's names: ``stability``, ``stability_map`` and
    ``steady_state`` are functions named like their modules; importing such a module
    binds the module to the package attribute, so bind its function instead (as the
    eager ``from .stability import stability`` did)."""

    def __setattr__(self, name, value):
        if (isinstance(value, types.ModuleType) and value.__name__ == f"{__name__}.{name}"
                and name in _MODULE_OF and _MODULE_OF[name] == name):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


__all__ = [
    "CampbellResult", "CriticalSpeed", "campbell_diagram", "critical_speeds", "whirl_modes",
    "ResponseResult", "complex_amplitudes", "dissipated_power", "unbalance_response",
    "SteadyStateResult", "command_curve", "operating_points", "steady_state",
    "StabilityResult", "stability", "monodromy", "monodromy_solve_ivp", "floquet_growth_rate",
    "rotating_growth_rate", "rotating_frame_valid",
    "StabilityMapResult", "stability_map", "stability_map_for", "as_path", "critical_damping_ratio",
    "UJointResult", "ujoint_spectrum", "fourier_coefficients",
]
