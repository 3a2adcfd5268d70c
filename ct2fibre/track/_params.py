"""Tracking parameters with the Avizo XFiber names, in μm (defaults: the study's Table 2)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from .._shared.errors import InputError

__all__ = ["TrackParams"]

_CANDIDATES = ("slice-peaks", "dense")
_SEARCH = ("exhaustive", "coarse-to-fine")


@dataclass(frozen=True)
class TrackParams:
    """Parameters of cylinder correlation and trace correlation lines.

    The first thirteen fields carry the names and meaning of Avizo XFiber's
    *Cylinder Correlation* and *Trace Correlation Lines* modules; their
    defaults are the values of the reference study (seed 000, Table 2).
    Lengths are in μm (converted with the voxel size), angles in degrees,
    correlations and qualities on XFiber's 0–100 scale.

    Parameters
    ----------
    cylinder_length_um : float
        Length of the cylinder template along its axis.
    angular_sampling_deg : float
        Spacing of the template orientations (a near-uniform spiral set on
        the cone or hemisphere of allowed orientations).
    mask_radius_um : float
        Radius of the mask cylinder: the correlation is computed over this
        cylinder; the template falls linearly from 1 at ``outer_radius_um``
        to 0 here, so fibres of radius between the two correlate best.
    outer_radius_um : float
        Radius of the template's solid (bright) core.
    inner_radius_um : float
        Radius of a dark core inside the template (hollow fibres); 0 = solid.
    min_seed_correlation : float
        A line starts only at a candidate whose correlation reaches this.
    min_continuation_quality : float
        Tracing stops when no point in the search cone reaches this quality.
    direction_coefficient : float
        Weight (0–1) of direction agreement against correlation in the
        continuation quality (formula in :func:`ct2fibre.track.track_fibres`).
    min_distance_um : float
        Minimum distance between two lines: candidates closer than this to
        an existing line belong to it and cannot seed or extend another.
    min_length_um : float
        Lines shorter than this (curved length) are dropped.
    search_cone_length_um : float
        Reach of the search cone ahead of the current point.
    search_cone_angle_deg : float
        Half-angle of the search cone around the current direction.
    min_step_pct : float
        Steps shorter than this percentage of the cone length are not taken.
    orientation_cone_deg : float
        Half-angle around the yarn (z) axis of the orientations searched by
        the cylinder correlation. Staple yarn fibres lie mostly within 30°;
        90 searches the full hemisphere.
    smoothing_um : float
        Standard deviation of the Gaussian applied to the grey values before
        correlating (noise suppression); 0 disables it.
    candidates : {"slice-peaks", "dense"}
        ``"slice-peaks"``: the orientation search runs only at per-slice
        maxima of a short axis-aligned cylinder correlation (fast).
        ``"dense"``: at every voxel (XFiber's exhaustive map; slow).
    orientation_search : {"coarse-to-fine", "exhaustive"}
        ``"coarse-to-fine"`` (default) evaluates a set twice as coarse and then the
        orientations of the full set within 1.5 × the sampling of its best, on
        every third slice; between them a candidate continuing a fibre of the
        adjacent key slice searches only near that fibre's orientation;
        ``"exhaustive"`` evaluates every orientation of the set at every
        candidate (same accuracy on the ring-spun phantom, more CPU time; see
        benchmarks/bench_track.py part A).
    max_gap_um : float
        A step of the trace may not cross more than this length of fibre
        without candidate centres (so a line stops at a fibre end instead of
        jumping to the next staple fibre on the same path); at least one
        slice. Staple fibres following each other in a yarn lane can be
        nearly collinear with only a few μm of dark axis between their
        (rounded) tips: 2.5 μm separates them on the phantoms (bench part F)
        while still bridging single-slice drop-outs of the candidates.
    centreline_window_um : float
        Length of the local quadratic fit that smooths each traced line into
        the output centreline (0: raw per-slice points).
    """

    cylinder_length_um: float = 20.0
    angular_sampling_deg: float = 5.0
    mask_radius_um: float = 5.5
    outer_radius_um: float = 4.0
    inner_radius_um: float = 0.0
    min_seed_correlation: float = 80.0
    min_continuation_quality: float = 40.0
    direction_coefficient: float = 0.5
    min_distance_um: float = 7.0
    min_length_um: float = 250.0
    search_cone_length_um: float = 30.0
    search_cone_angle_deg: float = 20.0
    min_step_pct: float = 10.0
    orientation_cone_deg: float = 35.0
    smoothing_um: float = 0.8
    candidates: str = "slice-peaks"
    orientation_search: str = "coarse-to-fine"
    centreline_window_um: float = 20.0
    max_gap_um: float = 2.5

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.type in ("float", float):
                v = getattr(self, f.name)
                try:
                    v = float(v)
                except (TypeError, ValueError):
                    raise InputError(f"TrackParams.{f.name} must be a number, got {v!r}") from None
                if not math.isfinite(v):
                    raise InputError(f"TrackParams.{f.name} must be finite, got {v!r}")
                object.__setattr__(self, f.name, v)

        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise InputError(f"TrackParams.{msg}")

        need(self.cylinder_length_um > 0, f"cylinder_length_um must be > 0 μm, got {self.cylinder_length_um}")
        need(0 < self.angular_sampling_deg <= 45, f"angular_sampling_deg must be in (0, 45], got {self.angular_sampling_deg}")
        need(self.outer_radius_um > 0, f"outer_radius_um must be > 0 μm, got {self.outer_radius_um}")
        need(
            0 <= self.inner_radius_um < self.outer_radius_um,
            f"inner_radius_um must be in [0, outer_radius_um={self.outer_radius_um}), got {self.inner_radius_um}",
        )
        need(
            self.mask_radius_um > self.outer_radius_um,
            f"mask_radius_um must exceed outer_radius_um={self.outer_radius_um} μm (the correlation "
            f"needs background around the template), got {self.mask_radius_um}",
        )
        for name in ("min_seed_correlation", "min_continuation_quality"):
            v = getattr(self, name)
            need(0 <= v <= 100, f"{name} must be on the 0–100 scale, got {v}")
        need(0 <= self.direction_coefficient <= 1, f"direction_coefficient must be in [0, 1], got {self.direction_coefficient}")
        need(self.min_distance_um >= 0, f"min_distance_um must be >= 0 μm, got {self.min_distance_um}")
        need(self.min_length_um >= 0, f"min_length_um must be >= 0 μm, got {self.min_length_um}")
        need(self.search_cone_length_um > 0, f"search_cone_length_um must be > 0 μm, got {self.search_cone_length_um}")
        need(0 < self.search_cone_angle_deg < 90, f"search_cone_angle_deg must be in (0, 90), got {self.search_cone_angle_deg}")
        need(0 <= self.min_step_pct < 100, f"min_step_pct must be in [0, 100), got {self.min_step_pct}")
        need(0 <= self.orientation_cone_deg <= 90, f"orientation_cone_deg must be in [0, 90], got {self.orientation_cone_deg}")
        need(self.smoothing_um >= 0, f"smoothing_um must be >= 0 μm, got {self.smoothing_um}")
        need(self.max_gap_um >= 0, f"max_gap_um must be >= 0 μm, got {self.max_gap_um}")
        need(self.centreline_window_um >= 0, f"centreline_window_um must be >= 0 μm, got {self.centreline_window_um}")
        need(self.candidates in _CANDIDATES, f"candidates must be one of {_CANDIDATES}, got {self.candidates!r}")
        need(
            self.orientation_search in _SEARCH,
            f"orientation_search must be one of {_SEARCH}, got {self.orientation_search!r}",
        )

    def replace(self, **changes) -> "TrackParams":
        """Return a copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise InputError(f"unknown TrackParams field(s): {', '.join(sorted(unknown))}")
        return TrackParams(**{**asdict(self), **changes})

    def as_dict(self) -> dict:
        """The parameters as a plain dict (e.g. to log or store with results)."""
        return asdict(self)
