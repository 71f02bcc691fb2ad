"""stick_mj: wall-climbing motion synthesis for 2D stick agents in MuJoCo physics.

Section, figure and table numbers in the docstrings ("report 3.7", "report Table 1") cite
Y. S. Patkuri, *Stick Solo*, CSci 8980 project report, University of Minnesota, 2022;
"the original" is its Rust implementation (github.com/yashsriram/stick-solo; [2020]: the
December 2020 code of the report's figures).
"""

__version__ = "0.1.0"
