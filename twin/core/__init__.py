"""The ground floor: errors, typed configs, files (scenario TOML, --set, JSON), the jit helpers.
Imports nothing of the twin above it."""
