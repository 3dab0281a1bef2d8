"""Deep Q-learning: rewards, replay, exploration, the TD update and the training loop."""
