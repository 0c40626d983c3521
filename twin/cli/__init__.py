"""The ``twin`` command line (the top of the package's layers: it may use every other).

``main`` is the entry point (``twin`` and ``python -m twin``): it dispatches to the
commands and turns every failure into one line and an exit status (``exits``).  ``parser``
holds every subcommand's arguments, ``args`` the argument types (each rejects bad input
with one line), ``common`` what several commands share (the ``--plant`` and ``--set``
values).  One module per command or group: ``info`` (list, view), ``run`` (run,
export-log), ``reproduce`` (reproduce, report), ``sweep``, ``score`` and ``rig`` (replay,
calibrate).  ``output`` writes the JSON, .npz and .rrd files and formats the printed
tables; ``progress`` draws the progress bars.
"""
