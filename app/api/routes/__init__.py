"""Thin route handlers: validate, call one service function, return a schema."""
