"""ddh-twin: a physics-based digital twin of a double-pump direct driven hydraulics actuator.

Layers, data flowing one way: ``params`` (frozen SI dataclasses) -> ``hydraulics`` and ``motor``
(pure functions) -> ``plant`` (MuJoCo coupling) -> ``runner`` (owns time) -> ``Result``.
"""

from twin.core.errors import ConfigError, DivergenceError, TwinError

__version__ = "0.1.0"

__all__ = ["ConfigError", "DivergenceError", "TwinError", "__version__"]
