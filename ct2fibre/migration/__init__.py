"""Hearle fibre migration: Y = (r/R)², mean position Ȳ, RMS deviation D, intensity I, factor K.

``analyse_migration(fibres, yarn)`` works on fibre and yarn files (μm, I and
K per mm); ``hearle_arrays`` is the vectorised core on plain arrays, cheap
enough to run on every solver output frame (dynamic migration), with
``yarn_profile_from_points`` to get the yarn centre and radius from a
deformed frame itself, or ``yarn_from_fibres`` to measure it from fibre
centrelines exactly as ``ct2fibre centreline`` measures a scan (the stage's R).
"""

from ._analyse import (
    MigrationResult,
    analyse_migration,
    migration_summary,
    write_migration_csv,
    write_migration_summary,
)
from ._hearle import HearleArrays, hearle_arrays, yarn_profile_from_points
from ._plot import plot_migration
from ._raster import fibre_sections, yarn_from_fibres

__all__ = [
    "analyse_migration",
    "MigrationResult",
    "write_migration_csv",
    "migration_summary",
    "write_migration_summary",
    "plot_migration",
    "hearle_arrays",
    "HearleArrays",
    "yarn_profile_from_points",
    "yarn_from_fibres",
    "fibre_sections",
]
