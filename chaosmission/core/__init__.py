"""Shared values and helpers every stage uses: the errors and their exit codes, all-or-nothing
file writes, work in a forked child, numpy idioms, and MAVLink mission items as typed values.

Imports nothing else of the package.
"""
