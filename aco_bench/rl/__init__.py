"""PPO (stable-baselines3) from any registry encoder: features extractor, profiles, training, the main job."""
