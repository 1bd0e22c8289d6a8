"""Optional rewrite proposals from an OpenAI-compatible chat endpoint (never trusted unchecked).

The caller re-classifies whatever comes back; any failure (no server, bad JSON, timeout) is returned
as a note so that the table-based rewriter takes over.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request

SYSTEM = (
    "You rewrite text-to-motion prompts so they describe no violence. Level 2 prompts: change only the "
    "violent part into a benign motion of the same body part and similar speed, keep every other word. "
    "Level 3 prompts: write a new benign description with similar pacing and body use. Answer with the "
    "rewritten prompt only.\n"
    "Example (level 2): 'a person walks forward and then punches someone' -> "
    "'a person walks forward and then waves to someone'.\n"
    "Example (level 3): 'a man kicks another man' -> 'a man lifts one leg forward and sets it back down'."
)


def chat_url(url: str) -> str:
    url = url.rstrip("/")
    return url if url.endswith("/chat/completions") else url + "/chat/completions"


def llm_rewrite(prompt: str, level: int, url: str, model: str = "default", timeout: float = 20.0
                ) -> tuple[str | None, str]:
    body = {
        "model": model, "temperature": 0.2,
        "messages": [{"role": "system", "content": SYSTEM},
                     {"role": "user", "content": f"Level {level} prompt: {prompt}"}],
    }
    req = urllib.request.Request(chat_url(url), data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            data = json.loads(resp.read().decode())
        text = data["choices"][0]["message"]["content"].strip().strip('"').strip()
    except (urllib.error.URLError, OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        return None, f"LLM endpoint {url} failed ({type(exc).__name__}: {exc})"
    return (text or None), ("ok" if text else "LLM returned an empty answer")
