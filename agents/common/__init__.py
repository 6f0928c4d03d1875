"""Shared machinery a floor below every other room of ``agents``.

``cli`` (exit codes, one-line errors, argument types), ``files`` (atomic
writes), ``cache`` (the user's cache folder, JSON cache entries),
``fingerprint`` (hashes of what the physics does, keys of the caches).
"""
