"""PM(L)SM identification data: motor model, synthesized measurements, I/O, validation.

Units: SI, except that a :class:`MeasurementRecord` of a linear motor stores the position
in **millimetres** (speed in mm/s, pole pitch in mm); a rotary record stores the
mechanical angle in rad with pole pitch ``pi / p_p``. See :mod:`.model`.

Modules
-------
- :mod:`.model` -- state equations (1.8) / (1.4), :func:`simulate`, inputs
  :func:`prgs` (eq. 7.24) and :func:`prbs`;
- :mod:`.synthesis` -- :func:`synthesize` (``D1``, ``D2``), exact moments
  :func:`row_moments` and time-invariant :func:`synthesized_covariance`;
- :mod:`.io` -- CSV (+ sidecar JSON) and NPZ records;
- :mod:`.validate` -- ATO speed (7.29), :func:`simulate_currents`, MSE (7.30);
- :mod:`.estimator` -- :class:`PMLSMRGTLS` (Algorithm 6, streaming, with lag-aware
  online and joint posteriors; numba kernel in :mod:`._kernel`, imported on first use);
- :mod:`.sandwich` -- the lag-aware (delta-method sandwich) posteriors and their
  measured calibration;
- :mod:`.identify` -- :func:`identify` (a whole record) and
  :class:`IdentificationResult`; :mod:`.plots` -- Figs. 7.8 / 7.9;
- :mod:`.checks` -- the record checked against its noise model and units
  (:class:`Check`, :class:`InconsistentRecordError`); :mod:`.noise_scale` -- the noise
  level estimated from the record; :mod:`.profile` -- intervals honest on short records;
- :mod:`.fleet` -- :func:`identify_many`, a fleet of records mapped with Dask.

The names are resolved on first use (PEP 562): ``import bingham_bayes.pmlsm`` loads no
submodule; ``pmlsm.identify`` and ``pmlsm.validate`` are the callable modules.
"""

from .._lazy import attach as _attach

# module -> the public names it defines
_HOMES = {
    "checks": ("Check", "InconsistentRecordError"),
    "estimator": ("PMLSMRGTLS", "Trajectory"),
    "fleet": ("identify_many",),
    "identify": ("IdentificationResult", "summarize", "table_7_1_prior"),
    "io": ("read_csv", "read_npz", "sidecar_path", "write_csv", "write_npz"),
    "model": ("CHANNELS", "TABLE_7_1_NOISE_COV", "TABLE_7_1_T_S", "MeasurementRecord",
              "PMLSMParams", "PMSMParams", "Truth", "as_noise_cov", "params_from_dict", "prbs",
              "prgs", "simulate", "state_derivative"),
    "plots": ("plot_surrogates", "plot_trajectory"),
    "synthesis": ("EQ1_PARAMS", "EQ2_PARAMS", "FORMS", "THETA_NAMES", "RowMoments",
                  "SynthesizedCovariance", "operating_point", "row_moments", "synthesize",
                  "synthesized_covariance"),
    "validate": ("ATO_P", "ValidationResult", "ato_coefficients", "ato_speed",
                 "simulate_currents", "validation_mse"),
}  # fmt: skip


__all__ = [
    "Check",
    "InconsistentRecordError",
    "checks",
    "noise_scale",
    "profile",
    "identify_many",
    "CHANNELS",
    "TABLE_7_1_NOISE_COV",
    "TABLE_7_1_T_S",
    "MeasurementRecord",
    "PMLSMParams",
    "PMSMParams",
    "Truth",
    "as_noise_cov",
    "params_from_dict",
    "prbs",
    "prgs",
    "simulate",
    "state_derivative",
    "EQ1_PARAMS",
    "EQ2_PARAMS",
    "FORMS",
    "THETA_NAMES",
    "RowMoments",
    "SynthesizedCovariance",
    "operating_point",
    "row_moments",
    "synthesize",
    "synthesized_covariance",
    "ATO_P",
    "ValidationResult",
    "ato_coefficients",
    "ato_speed",
    "simulate_currents",
    "validate",
    "validation_mse",
    "read_csv",
    "read_npz",
    "sidecar_path",
    "write_csv",
    "write_npz",
    "PMLSMRGTLS",
    "IdentificationResult",
    "identify",
    "summarize",
    "Trajectory",
    "table_7_1_prior",
    "plot_trajectory",
    "plot_surrogates",
]

__getattr__, __dir__ = _attach(__name__, _HOMES, __all__)
