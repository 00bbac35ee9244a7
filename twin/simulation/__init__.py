"""Time: the runner (one loop for compiled and Python controllers, the result arrays) and the
metrics computed from every physics step."""
