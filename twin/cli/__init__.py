"""The ``twin`` command line.

``main`` holds the subcommands, ``args`` the argument types (each rejects bad input with
one line), ``output`` the JSON, .npz and .rrd writers and the printed tables.
"""
