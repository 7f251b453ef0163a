"""The typed TOML table reader, :mod:`estimation.tables` (one reader for every table).

Scenario, planner and noise tables are all read by the same rules; this module is
the planner's name for them.
"""

from estimation.tables import ScenarioError, Table, read_toml

__all__ = ["ScenarioError", "Table", "read_toml"]
