"""artimo.hw_bridge."""

__all__: list[str] = []
