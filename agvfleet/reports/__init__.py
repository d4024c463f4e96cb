"""Reports written to files: Markdown text and PNG figures (matplotlib, Agg backend)."""

__all__: list[str] = []
