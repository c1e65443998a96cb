"""aegis: human-attention-guided reinforcement learning for driving (SUMO + TorchRL).

After "AEGIS: Human Attention-based Explainable Guidance for Intelligent Vehicle Systems"
(CHI 2025). The data flow is simulate → render → env → transforms → policy → loss → trainer.
"""

from __future__ import annotations

__version__ = "0.1.0"
