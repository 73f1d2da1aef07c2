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
from .campbell import CampbellResult, CriticalSpeed, campbell_diagram, critical_speeds, whirl_modes
from .response import ResponseResult, complex_amplitudes, dissipated_power, unbalance_response
from .stability import (
    StabilityResult,
    floquet_growth_rate,
    monodromy,
    monodromy_solve_ivp,
    rotating_frame_valid,
    rotating_growth_rate,
    stability,
)
from .stability_map import StabilityMapResult, as_path, critical_damping_ratio, stability_map, stability_map_for
from .steady_state import SteadyStateResult, command_curve, operating_points, steady_state
from .ujoint import UJointResult, fourier_coefficients, ujoint_spectrum

__all__ = [
    "CampbellResult", "CriticalSpeed", "campbell_diagram", "critical_speeds", "whirl_modes",
    "ResponseResult", "complex_amplitudes", "dissipated_power", "unbalance_response",
    "SteadyStateResult", "command_curve", "operating_points", "steady_state",
    "StabilityResult", "stability", "monodromy", "monodromy_solve_ivp", "floquet_growth_rate",
    "rotating_growth_rate", "rotating_frame_valid",
    "StabilityMapResult", "stability_map", "stability_map_for", "as_path", "critical_damping_ratio",
    "UJointResult", "ujoint_spectrum", "fourier_coefficients",
]
