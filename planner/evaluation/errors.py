"""The evaluator's error class, in a light module the CLI can import before the evaluator."""

from __future__ import annotations


class EvaluationError(ValueError):
    """An evaluation that cannot give valid metrics: bad arguments or non-finite statistics."""
