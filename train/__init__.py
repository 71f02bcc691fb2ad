"""The training scripts (``python -m train.cem_neck``, ``python -m train.ppo``), CleanRL style.

"report 3.9, Table 1" and the like cite the report of :mod:`stick_mj` (Patkuri, *Stick Solo*, 2022).
"""
