"""Vehicle: the link (mavsdk, loaded only here), the pre-flight parameter check, upload with
read-back, and flying a sortie.

Imports ``core``, ``field``, ``planning`` and ``mission``.
"""
