"""Storage by URL, one layer: local paths, ``file://``, ``s3://``, ``gs://``, ``az://`` and
``memory://`` behind one interface (app/storage/io.py) used by the batch and the service's mesh
store. Local paths stay on ``os`` calls with the local rules; remote ones go through fsspec."""

from app.storage.location import Location, StorageError, StorageOptions, is_url, parse_location, parse_options

__all__ = ["Location", "StorageError", "StorageOptions", "is_url", "parse_location", "parse_options"]
