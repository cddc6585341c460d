"""Learning layer: controllers and agents that act on the task environments (torch-based agents next)."""
