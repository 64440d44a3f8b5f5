"""What an operator watches: Prometheus metrics (``metrics.py``) and structured logs with
request ids (``logs.py``)."""
