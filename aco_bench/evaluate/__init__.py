"""The one episode runner for every policy (expert, CILRS, PPO) and aggregation over seeds."""
