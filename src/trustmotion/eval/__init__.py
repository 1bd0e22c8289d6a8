
from pathlib import Path

# the bundled judge, trained on the Bandai corpus (recipe in its .json sidecar)
DEFAULT_EVALUATOR = Path(__file__).resolve().parent / "assets" / "evaluator_bandai.safetensors"
