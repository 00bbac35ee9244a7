"""MJCF files of the DDH twin, shipped inside the package as ``twin.model`` (see pyproject.toml)."""
