"""SQLAlchemy ORM models, one module per aggregate; importing this package registers them all."""

from app.models.job import RefitJob
from app.models.telemetry import PrognosisSnapshot, TelemetryBatch, TelemetryRollup
from app.models.valve import Valve
from app.models.valve_model import Surrogate, ValveModel

__all__ = ["PrognosisSnapshot", "RefitJob", "Surrogate", "TelemetryBatch", "TelemetryRollup", "Valve", "ValveModel"]
