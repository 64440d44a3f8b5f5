"""Request and response models of the API (pydantic), and the fast telemetry body parser."""
