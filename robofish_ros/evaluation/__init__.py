"""Evaluation layer: the paper's protocols, the batched runner, per-episode metrics, statistics,
paired comparison, validation during training and figures (the ``evaluate``, ``compare`` and
``report`` commands are in :mod:`robofish_ros.apps`)."""
