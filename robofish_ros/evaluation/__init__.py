"""Evaluation layer: the paper's protocols, per-episode metrics, statistics, comparison and report."""
