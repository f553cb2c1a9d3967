import sys
from pathlib import Path

# Test modules share small fixtures builders (e.g. the synthetic wall map) by importing each other.
sys.path.insert(0, str(Path(__file__).parent))
