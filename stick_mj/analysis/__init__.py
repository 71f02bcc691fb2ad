"""Analysis: reach, plausibility of kinematic plans, plan files, neck-policy episodes."""
