"""Suite-wide collection order: the files with long tests first.

`make test` runs on two xdist workers and its wall time is the slower worker's.  A minute-long
end-to-end test picked up last leaves the other core idle for that minute; started first, the
short tests fill in around it (longest-processing-time-first scheduling).  The `slow` mark names
the long end-to-end tests.  Whole files move, in their collection order, and inside a file the
order is kept, so a module-scoped fixture is built no more often than before; the order is the
same in every worker (xdist requires that).
"""

from __future__ import annotations


def pytest_collection_modifyitems(session, config, items):
    """Stable sort: the test files holding a `slow`-marked test before the others."""
    heavy = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in heavy)
