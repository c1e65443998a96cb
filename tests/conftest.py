from __future__ import annotations

import os
import tempfile

# towns are generated into a per-session cache unless the user set one
os.environ.setdefault("AEGIS_CACHE_DIR", os.path.join(tempfile.gettempdir(), "aegis-test-cache"))
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")
