"""Live prognosis and alarm events: published inside the ingestion transaction, fanned out to every API
process through the database (sources.py), delivered to WebSocket subscribers with bounded
queues (hub.py)."""

from app.events.hub import EventHub
from app.events.publish import publish_alarm, publish_prognoses

__all__ = ["EventHub", "publish_alarm", "publish_prognoses"]
