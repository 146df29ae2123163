import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

from pathlib import Path

# The project's shared folder (the paper, reference robot files) sits beside the repository;
# MPIC_SHARED_DIR overrides it.
SHARED_DIR = Path(os.environ.get("MPIC_SHARED_DIR", Path(__file__).resolve().parents[2].parent / "shared"))
