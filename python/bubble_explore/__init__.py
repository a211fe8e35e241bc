"""bubble-explore: autonomous exploration with bubble space topological maps."""

from bubble_explore import _core  # noqa: F401  (fails loudly if the core is not built)

__version__ = "0.1.0"
