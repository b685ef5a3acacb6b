"""artimo.retarget."""

__all__: list[str] = []
