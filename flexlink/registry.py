"""Kind-name registries for arms, sensors, actuators and controllers, and the design functions
of the ``statespace`` controller kind.

Every kind, built-in or third-party, arrives through a Python entry point in the groups
``flexlink.arms``, ``flexlink.sensors``, ``flexlink.actuators``, ``flexlink.controllers`` and
``flexlink.designs``
(``[project.entry-points."flexlink.sensors"] my_gauge = "pkg.module:MyGauge"``; flexlink's own
are listed in its ``pyproject.toml``), so the registry imports no layer above it. ``register``
adds a kind at run time (tests, notebooks). Scenarios only ever name kinds: no code is evaluated
from a scenario.
"""

from __future__ import annotations

from importlib.metadata import entry_points


class Registry:
    def __init__(self, what: str, group: str):
        self.what = what
        self.group = group
        self._kinds: dict[str, type] = {}
        self._points: dict | None = None  # entry points by kind name

    def register(self, kind: str):
        """Decorator: register a class (or a design function) under ``kind`` and set its ``kind``."""

        def decorate(cls):
            if kind in self._kinds:
                raise ValueError(f"{self.what} kind {kind!r} is registered twice")
            cls.kind = kind
            self._kinds[kind] = cls
            return cls

        return decorate

    def _entry_points(self) -> dict:
        """The group's entry points by kind name, the first of a name winning (read once; none
        is loaded)."""
        if self._points is None:
            self._points = {}
            for ep in entry_points(group=self.group):
                self._points.setdefault(ep.name, ep)
        return self._points

    def kinds(self) -> list[str]:
        return sorted(set(self._kinds) | set(self._entry_points()))

    def get(self, kind: str) -> type:
        """The class of ``kind``: a registered one, else its entry point's, loaded on first use
        (a scenario imports only the modules of the kinds it names)."""
        if kind not in self._kinds:
            point = self._entry_points().get(kind)
            if point is None:
                raise KeyError(f"unknown {self.what} kind {kind!r} (known: {', '.join(self.kinds())})")
            cls = point.load()
            cls.kind = kind
            self._kinds[kind] = cls
        return self._kinds[kind]


ARMS = Registry("arm", "flexlink.arms")
SENSORS = Registry("sensor", "flexlink.sensors")
ACTUATORS = Registry("actuator", "flexlink.actuators")
CONTROLLERS = Registry("controller", "flexlink.controllers")
DESIGNS = Registry("controller design", "flexlink.designs")
