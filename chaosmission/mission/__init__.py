"""Mission: the path cut into sorties, turned into MAVLink items and written out (.plan,
.waypoints, GeoJSON, preview, report), with the vehicle parameters each sortie needs.

Imports ``core``, ``field`` and ``planning``.
"""
