"""stick_mj: wall-climbing motion synthesis for 2D stick agents in MuJoCo physics."""

__version__ = "0.1.0"
