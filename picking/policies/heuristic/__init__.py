"""The scripted policies: the change-detection heuristic (paper, Exploration Heuristics; the learners'
exploration and a reference in evaluation) and uniform random."""

from .policy import HeuristicPolicy, RandomPolicy, object_regions, principal_axis

__all__ = ["HeuristicPolicy", "RandomPolicy", "object_regions", "principal_axis"]
