"""SQLAlchemy ORM models, one module per aggregate; importing this package registers them all."""

from app.models.alarm import Alarm, AlarmTransition
from app.models.job import RefitJob
from app.models.maintenance import MaintenanceEvent, ValveLife
from app.models.replay import ValveReplay
from app.models.telemetry import PrognosisSnapshot, TelemetryBatch, TelemetryRollup
from app.models.valve import Valve
from app.models.valve_model import Surrogate, ValveModel
from app.models.webhook import Webhook, WebhookDelivery
from app.models.worker_heartbeat import WorkerHeartbeat

__all__ = ["Alarm", "AlarmTransition", "MaintenanceEvent", "PrognosisSnapshot", "RefitJob", "Surrogate",
           "TelemetryBatch", "TelemetryRollup", "Valve", "ValveLife", "ValveModel", "ValveReplay", "Webhook",
           "WebhookDelivery", "WorkerHeartbeat"]
