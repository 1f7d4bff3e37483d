"""Turning runs into numbers: phase statistics, buffer composition, detection scores (``metrics``) and the
bootstrap and IQM estimators they rest on (``stats``)."""
