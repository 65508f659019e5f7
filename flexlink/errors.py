"""Layer 0: the one error a user sees for a bad scenario or argument.

Every message is one line, ``<file>: <key path>: <message>``, e.g.
``scenarios/x.toml: controllers.hub_pd.rate: Input should be greater than 0``; the front ends
print it and exit non-zero. Every layer raises it through ``keyed``.
"""

from __future__ import annotations


class ScenarioError(Exception):
    """A scenario that cannot be used; the message is one line naming file and key."""


def keyed(source: str, key: str, message: str) -> ScenarioError:
    """The error for ``key`` (a dotted path) of the scenario file ``source``."""
    return ScenarioError(f"{source}: {key}: {message}")
