"""Climbers: the report's route follower, the hanging, stance, model-predictive and PPO climbers."""
