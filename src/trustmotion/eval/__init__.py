
from pathlib import Path

# the bundled judge, trained on the Bandai corpus (recipe in its .json sidecar)
DEFAULT_EVALUATOR = Path(__file__).resolve().parent / "assets" / "evaluator_bandai.safetensors"
# the bundled content judge (which corpus content a motion shows), trained on the same corpus
DEFAULT_CONTENT_JUDGE = Path(__file__).resolve().parent / "assets" / "content_bandai.safetensors"
