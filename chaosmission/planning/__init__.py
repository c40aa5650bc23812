"""Planning: from the projected field to a safe chaotic path and its figures.

Grid, decomposition into rectangular sub-regions, the Standard map and the keyed guided method,
transitions through safety zones, the covering procedure, safe legs home, the flight-time model,
metrics, predictability, the independent safety gate, and the pipeline that chains them.
Imports ``core`` and ``field``.
"""
