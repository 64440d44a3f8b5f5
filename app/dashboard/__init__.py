"""The browser dashboard: static pages and modules under static/, served by the app itself."""

from app.dashboard.routes import install

__all__ = ["install"]
