"""Field input: the operator's geofence, no-fly zones and home, read from a file, projected to
a local metric frame, and fitted into the fence storage a vehicle has.

Imports ``core`` only.
"""
