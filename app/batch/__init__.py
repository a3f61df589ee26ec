"""Batch thumbnails: plan (which files, which outputs, what is up to date), the JSONL manifest,
the three-stage worker pipeline, and two engines (local processes, Ray actors)."""

from app.batch.plan import BatchError
from app.batch.runner import Failure, Summary, remove_stale_temps, thumbnails

__all__ = ["BatchError", "Failure", "Summary", "remove_stale_temps", "thumbnails"]
