"""Live prognosis events: published inside the ingestion transaction, fanned out to every API
process through the database, and delivered to WebSocket subscribers with bounded queues."""

from app.events.publish import publish_prognoses

__all__ = ["publish_prognoses"]
