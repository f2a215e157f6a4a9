import sys
from pathlib import Path

# tests/slab.py (structured meshes, test solver) is shared by the verification tests
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
