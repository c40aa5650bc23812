"""The command line: option groups, printing, and one module per sub-command. Holds no
planning or vehicle logic of its own; a command module holds nothing another command needs.
"""
