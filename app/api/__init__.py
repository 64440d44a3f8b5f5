"""The HTTP layer: dependencies (auth, body limit), thin route handlers, error translation."""
