"""The tasks, by name: the one list every layer reads (the tasks themselves are in core/tasks.py).
Light on purpose: the command line's choices read it without loading the model."""

TASKS = ("target", "obstacle", "station")
