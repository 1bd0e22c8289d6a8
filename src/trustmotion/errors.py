"""One exception type for every user-facing failure, so the CLI can print one clear line."""


class TrustmotionError(ValueError):
    """Bad input or a missing resource. The message is a complete one-line explanation."""
