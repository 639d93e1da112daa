"""Value-room tests run single-threaded (the CI machine has 2 shared cores)."""

from __future__ import annotations

import torch

torch.set_num_threads(1)
