"""Controllers: one per file, one interface (:class:`twin.control.base.Controller`)."""
