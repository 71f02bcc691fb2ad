"""The climbing task suite in the style of dm_control.suite: ``from tasks import suite``.

"report 3.8" and the like cite the report of :mod:`stick_mj` (Patkuri, *Stick Solo*, 2022).
"""
