"""Grid worlds (paper 002) in JAX: instances with BFS optima, tabular Q-learning and SARSA, and a
brax-API env that DQN trains on. `navjax.grid.learn` runs all three over batches of instances."""

from navjax.grid.env import GridEnv
from navjax.grid.tabular import TabularConfig, greedy_path
from navjax.grid.world import GridConfig, GridInstance, bfs_distances, random_instance, shortest_path_length

__all__ = ["GridConfig", "GridEnv", "GridInstance", "TabularConfig", "bfs_distances", "greedy_path",
           "random_instance", "shortest_path_length"]
