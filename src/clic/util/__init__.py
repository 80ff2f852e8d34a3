"""What every layer uses: argument checks, atomic files, helper processes, the progress bar.

:mod:`.arguments` (types, shapes, finiteness, sizes of what users give), :mod:`.files` (atomic
writes, output checks, bounded reads of regular files), :mod:`.process` (helper processes
that die with their parent), :mod:`.progress` (the programs' progress bar).
"""
