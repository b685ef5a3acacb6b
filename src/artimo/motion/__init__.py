"""artimo.motion."""

__all__: list[str] = []
