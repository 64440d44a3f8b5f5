"""valve-health's numerical library: the rotary valve actuator model, the lumped-damage UKF,
the moving fraction, the eq. 26 surrogate and RUL/EOL prediction (Daigle 2015).

Pure numpy/scipy/numba; it never touches the web, a database or the environment.
"""

from prognostics.errors import PrognosticsError, TelemetryError, ValveModelError
from prognostics.estimate import (
    IngestResult, Prognosis, ValveEstimate, ingest, ingest_and_predict_many, ingest_many, initial_estimate,
    predict, record_forecast,
)
from prognostics.surrogate import SurrogateDomain, SurrogateFit, fit_surrogate
from prognostics.ukf import FilterState, FilterTuning
from prognostics.valve import ValveParams

__all__ = [
    "FilterState", "FilterTuning", "IngestResult", "PrognosticsError", "Prognosis", "SurrogateDomain",
    "SurrogateFit", "TelemetryError", "ValveEstimate", "ValveModelError", "ValveParams", "fit_surrogate",
    "ingest", "ingest_and_predict_many", "ingest_many", "initial_estimate", "predict", "record_forecast",
]
