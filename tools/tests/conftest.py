import sys
from pathlib import Path

# The evaluation package lives in tools/, next to eval_set.py.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
