"""The twin inside other tools: Gymnasium environments (one and vectorised) and the FMU."""
