"""One exception type for every user-facing failure, so the CLI can print one clear line."""


class TrustmotionError(ValueError):
    """Bad input or a missing resource. The message is a complete one-line explanation in the library's terms;
    ``param`` names the setting at fault (a command-line ``dest``: ``reps``, ``realign_steps``), so the CLI can
    name its flag (``--reps``) without the library knowing about flags."""

    def __init__(self, message: str = "", *, param: str | None = None) -> None:
        super().__init__(message)
        self.param = param


class OutputExistsError(TrustmotionError):
    """An output path exists and replacing it was not asked for. The message names no flag (the library
    says "overwrite=True", the CLI "--overwrite"); ``path`` is the path in the way."""

    def __init__(self, path: object, what: str = "exists", replaceable: bool = True) -> None:
        from pathlib import Path

        self.path = Path(str(path))
        self.replaceable = replaceable  # whether asking to overwrite would get past it
        super().__init__(f"{self.path} {what}" + ("; not replaced" if replaceable else ""))
