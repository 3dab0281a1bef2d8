"""Recorded runs as Rerun recordings (``.rrd``): what the cell saw, what was chosen, how the arm moved.

:mod:`adqn.recording.live` keeps a pick loop's cycle folders (:class:`adqn.pickloop.record.CycleRecorder`)
and writes ``run.rrd`` beside them as the run goes; :mod:`adqn.recording.convert` turns a record folder
written earlier into the same ``run.rrd``; both log every cycle through :mod:`adqn.recording.run_log`.
rerun-sdk is an optional extra (``pip install 'adqn[view]'``), imported only here and only when used.
"""
