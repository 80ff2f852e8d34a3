"""The world around the loop: what pushes, what is measured, what the drives do, the plant.

:mod:`.environments` (walls, springs, prescribed forces), :mod:`.profiles` (forces of time:
the paper's Eq. (38)), :mod:`.sensors`, :mod:`.drives`, :mod:`.plant` (a plant that is not the
model: payloads, friction, armature), :mod:`.realism` (the realism settings as one record).
"""
