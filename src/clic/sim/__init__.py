"""The closed loop and its record.

:mod:`.simulator` (the sampled-data loop), :mod:`.native_loop` (compiled), :mod:`.backend`
(the backend chosen once), :mod:`.scenario` (what defines a run), :mod:`.controllers` (every
controller by name), :mod:`.run` (one scenario with one controller), :mod:`.recording` (the log
as it goes), :mod:`.guard` and :mod:`.diagnosis` (divergence and its likely cause),
:mod:`.result` (the record and its file), :mod:`.metrics` and :mod:`.contact` (figures of
merit).
"""
