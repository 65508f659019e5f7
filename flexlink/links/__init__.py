"""Layer 2: link discretizations behind one interface (``Link``)."""

from flexlink.links.base import Link
from flexlink.links.chain import ChainLink

DISCRETIZATIONS: dict[str, type[Link]] = {"chain": ChainLink}

try:  # the flex discretization registers itself once its module exists
    from flexlink.links.flex import FlexLink

    DISCRETIZATIONS["flex"] = FlexLink
except ImportError:  # pragma: no cover
    pass

__all__ = ["Link", "ChainLink", "DISCRETIZATIONS"]
