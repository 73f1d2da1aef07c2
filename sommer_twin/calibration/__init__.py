"""Calibration: the twin of *one* machine, fitted to a recording of it (``sommer-twin fit``).

Every parameter of a scenario comes from the chapter's tables (several inferred); a
rig differs.  This package turns a rosbag2/MCAP bag of the rig's JointState topics
(any rate, uneven stamps, noise, gaps, its own topic and joint names) into estimates of
chosen scenario keys, with standard errors, correlations and residuals, and writes the
fitted scenario as a parameter file the nodes and the supervision run on.

``recorded``      the bag's channels (:func:`read_run`, remapping, windows)
``conditioning``  noise levels, the input's conditioning (total variation), state estimates
``problem``       free parameters, what the model predicts, the shooting segments
``solver``        Levenberg-Marquardt on the arrow-structured normal equations (converged or
                  stalled), the covariance of what the data determine (NaN for the rest)
``fit``           :func:`fit.fit`: the whole estimate (optionally with sensor offsets)
``result``        :class:`FitResult` (text, JSON, plot, the fitted scenario file)
``rig``           rig-like bags from a perturbed plant (:func:`record_rig_bag`; the plant by
                  the model's RK4 or by scipy's DOP853, sensor noise and offsets)
``evaluation``    the evaluation rows: mismatched plants, true values recovered
``detection``     the detector's rows on rig-like bags (one written by DOP853), judged on the
                  plant's noise-free record

ROS-free (it reads bags with :mod:`sommer_twin.recording.mcap_scan`); the command is
:mod:`sommer_twin.cli.fit`; the numerical choices are in ``docs/calibration.md``.
"""
from .. import lazy_exports

# (the estimate itself is ``sommer_twin.calibration.fit.fit``: a package attribute ``fit``
# would be shadowed by the submodule of that name once it is imported)
_EXPORTS = {
    "recorded": ("read_run", "RecordedRun", "Channel"),
    "result": ("FitResult", "ParameterEstimate", "write_scenario_file"),
    "rig": ("RigRecipe", "record_rig_bag", "SAMPLE_RIG_BAG"),
    "evaluation": ("fit_rows", "FIT_CASES"),
    "detection": ("bag_rows", "BAG_CASES"),
}
__all__ = sorted(n for names in _EXPORTS.values() for n in names)
_module_of, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
