"""preview.png: one picture an operator can check a patrol against before flying it.

Left: the field in local metres (equal aspect, so distances and angles look as they are):
geofence and its margin, no-fly zones with their margins hatched, sub-regions, safety
zones, each sortie's chaotic run in its own colour, transitions dashed, the safe legs to and
from home dotted, home, a scale bar, and where on Earth the field is: longitude along the
top edge and latitude along the right edge, in degrees. Right: how often each swath-sized cell
is passed over the whole patrol, with the share of what the camera can reach seen in the
title, so gaps and hot spots show.

Everything is drawn with collections (one artist per kind, not one per leg), which keeps a
10 000-waypoint patrol quick to render; matplotlib runs on the Agg backend, so no display
is needed.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import shapely
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MplPath
from matplotlib.ticker import Formatter, MaxNLocator
from matplotlib.transforms import offset_copy
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from chaosmission.core.atomic import atomic_write_bytes
from chaosmission.field.projection import LocalFrame, latitude_text, longitude_text
from chaosmission.mission.outputs import safety_zones  # noqa: E402
from chaosmission.mission.sorties import Patrol, Sortie  # noqa: E402
from chaosmission.planning.coverage import TRANSITION
from chaosmission.planning.decomposition import Rect
from chaosmission.planning.metrics import (  # noqa: E402
    free_swath_cells,
    legs_per_swath_cell,
    swath_cells_shape,
)
from chaosmission.planning.pipeline import Plan  # noqa: E402

SORTIE_COLOURS = colormaps["tab10"].colors
DPI = 110
#: 1e-6 degree is a tenth of a metre: more decimals would write noise.
MAX_DEGREE_DECIMALS = 6
#: The latitude ticks' labels stand upright, so they and their axis label take two text
#: lines' width beside the field panel, whatever the digits: the legend goes beyond them.
LEGEND_OFFSET_PT = 42.0


def write_preview(plan: Plan, patrol: Patrol, path: str | os.PathLike[str]) -> Path:
    """Render the preview and write it as a PNG at ``path`` atomically."""
    return atomic_write_bytes(path, preview_png(plan, patrol))


def preview_png(plan: Plan, patrol: Patrol) -> bytes:
    """The preview as PNG bytes."""
    buffer = io.BytesIO()
    render_preview(plan, patrol).savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()


def render_preview(plan: Plan, patrol: Patrol) -> Figure:
    """The two-panel figure: field and patrol, and the visit-count heat map."""
    minx, miny, maxx, maxy = plan.local.geofence.bounds
    aspect = (maxy - miny) / max(maxx - minx, 1e-9)
    height = float(np.clip(5.6 * aspect + 1.4, 4.0, 11.0))
    # A bare Figure on the Agg canvas: pyplot's state machine is not needed for a file,
    # and importing it costs a seventh of a second.
    figure = Figure(figsize=(20, height), layout="constrained")
    FigureCanvasAgg(figure)
    field_ax, heat_ax, curve_ax = figure.subplots(1, 3, width_ratios=(1, 1, 0.55))
    draw_field(field_ax, plan)
    draw_patrol(field_ax, plan, patrol)
    draw_heat_map(heat_ax, plan, patrol)
    draw_coverage_curve(curve_ax, plan)
    for ax in (field_ax, heat_ax):
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_xlim(*_padded(plan.local.geofence.bounds[0::2]))
        ax.set_ylim(*_padded(plan.local.geofence.bounds[1::2]))
        add_scale_bar(ax)
    add_degree_axes(field_ax, plan.local.frame)
    figure.suptitle(preview_title(plan, patrol))
    return figure


def preview_title(plan: Plan, patrol: Patrol) -> str:
    """The field's file name (no folders: they may name the operator or the customer) and
    no part of the seed, since the picture is what gets shared; then the patrol's size."""
    sorties = len(patrol.sorties)
    return (f"{Path(plan.field.source).name if plan.field else 'field'}: "
            f"{sorties} sortie{'' if sorties == 1 else 's'}, "
            f"{patrol.total_length_m / 1000:.1f} km, "
            f"{patrol.total_flight_time_s / 60:.0f} min as {plan.settings.firmware} flies it")


def draw_coverage_curve(ax, plan: Plan) -> None:
    """Coverage of what the camera can reach after each tenth of the planned path."""
    curve = plan.metrics.surveillance.coverage_curve
    tenths = np.arange(0, len(curve) + 1) / len(curve)
    km = tenths * plan.metrics.path_length_m / 1000
    ax.plot(km, [0.0, *curve], marker="o", color="tab:blue")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("path flown (km)")
    ax.set_ylabel("share of what the camera can reach")
    ax.grid(alpha=0.3)
    watch = plan.metrics.surveillance
    revisit = ("" if watch.revisit_mean_min is None else
               f"\nrevisit mean {watch.revisit_mean_min:.1f} min, max {watch.revisit_max_min:.1f}")
    # The sorties' legs to and from home see more (the heat map's figure); the curve is the
    # chaotic path's own, so the title says so rather than show a second, smaller total.
    ax.set_title(f"along the chaotic path alone: {curve[-1]:.1%}{revisit}")


def _padded(limits: tuple[float, float], share: float = 0.04) -> tuple[float, float]:
    low, high = limits
    pad = (high - low) * share
    return low - pad, high + pad


def draw_field(ax, plan: Plan) -> None:
    """Geofence with its margin, no-fly zones with theirs, sub-regions and safety zones."""
    local, s = plan.local, plan.settings
    _outline(ax, local.geofence, color="black", lw=1.4, label="geofence")
    allowance = f" + {s.tracking_allowance_m:g} m tracking" if s.tracking_allowance_m else ""
    if s.fence_clearance_m > 0:
        _outline(ax, local.geofence.buffer(-s.fence_clearance_m), color="black", lw=0.7,
                 ls="--", label=f"fence margin {s.fence_margin_m:g} m{allowance}")
    for k, zone in enumerate(local.nofly):
        if s.nofly_clearance_m > 0:
            ax.add_patch(_patch(zone.buffer(s.nofly_clearance_m), facecolor="none",
                                edgecolor="tab:red", hatch="///", lw=0.6, alpha=0.6,
                                label=f"no-fly margin {s.nofly_margin_m:g} m{allowance}"
                                if k == 0 else None))
        ax.add_patch(_patch(zone, facecolor="tab:red", edgecolor="darkred", alpha=0.45,
                            lw=0.8, label="no-fly zone" if k == 0 else None))
    regions = [_rect_xy(plan, r.rect) for r in plan.decomposition.subregions]
    ax.add_collection(PolyCollection(regions, facecolor="none", edgecolor="0.6", lw=0.4,
                                     label="sub-regions"))
    zones = [_rect_xy(plan, z.rect) for z in safety_zones(plan)]
    if zones:
        ax.add_collection(PolyCollection(zones, facecolor="gold", edgecolor="darkgoldenrod",
                                         alpha=0.25, lw=0.5, label="safety zones"))


def draw_patrol(ax, plan: Plan, patrol: Patrol) -> None:
    """Each sortie's chaotic legs in its colour, transitions dashed, home legs dotted."""
    chaotic, colours, transitions, home_legs = [], [], [], []
    for sortie in patrol.sorties:
        segments = np.stack([sortie.xy[:-1], sortie.xy[1:]], axis=1)
        is_chaotic, is_transition = leg_kinds(plan, sortie)
        chaotic.append(segments[is_chaotic & ~is_transition])
        colours += [SORTIE_COLOURS[(sortie.index - 1) % len(SORTIE_COLOURS)]] * int(
            (is_chaotic & ~is_transition).sum())
        transitions.append(segments[is_transition])
        home_legs.append(segments[~is_chaotic])
    width = 0.5 if sum(len(c) for c in chaotic) > 2000 else 0.9
    _add_lines(ax, _stack(chaotic), colors=colours, lw=width,
               label="chaotic path (colour = sortie)")
    _add_lines(ax, _stack(transitions), colors="black", lw=0.6 * width, alpha=0.7,
               linestyles="--", label="transitions")
    _add_lines(ax, _stack(home_legs), colors="0.25", lw=0.9, linestyles=":",
               label="legs to/from home")
    hx, hy = patrol.home_xy
    ax.plot([hx], [hy], marker="*", ms=14, color="tab:blue", mec="black", ls="none",
            label="home" if patrol.home_source == "field" else "home (path start)")
    # Right of the axes, clear of the latitude ticks (add_degree_axes).
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, framealpha=0.9,
              bbox_transform=offset_copy(ax.transAxes, ax.figure, x=LEGEND_OFFSET_PT,
                                         units="points"))
    ax.set_title("field, sub-regions and sorties")


def _add_lines(ax, segments: np.ndarray, **style) -> None:
    """A LineCollection, left out when empty (an empty one breaks the legend)."""
    if len(segments):
        ax.add_collection(LineCollection(segments, **style))


def leg_kinds(plan: Plan, sortie: Sortie) -> tuple[np.ndarray, np.ndarray]:
    """Per leg of a sortie: whether it is part of the chaotic path, and a transition step."""
    legs = len(sortie.xy) - 1
    end = np.arange(1, legs + 1)
    is_chaotic = (end - 1 >= sortie.chaotic.start) & (end < sortie.chaotic.stop)
    path_index = np.clip(sortie.path_first + end - sortie.chaotic.start, 0,
                         len(plan.path.kind) - 1)
    is_transition = is_chaotic & (plan.path.kind[path_index] == TRANSITION)
    return is_chaotic, is_transition


def draw_heat_map(ax, plan: Plan, patrol: Patrol) -> None:
    """Legs passing through each swath-sized cell whose centre is free, over all sorties."""
    counts, corners_x, corners_y = visit_grid(plan, patrol)
    # The legs to and from home are flown by every sortie; capping the scale at the 98th
    # percentile keeps the chaotic path's spread readable. Cells never passed are grey.
    passed = counts.compressed()[counts.compressed() > 0]
    top = max(2.0, float(np.percentile(passed, 98))) if len(passed) else 2.0
    cmap = colormaps["viridis"].with_extremes(under="0.82", over="orangered")
    mesh = ax.pcolormesh(corners_x, corners_y, counts, cmap=cmap, vmin=1, vmax=top,
                         shading="flat")
    bar = ax.figure.colorbar(mesh, ax=ax, shrink=0.8, extend="both",
                             label="passes per cell (grey: none)")
    bar.locator = MaxNLocator(integer=True)
    bar.update_ticks()
    _outline(ax, plan.local.geofence, color="black", lw=1.0)
    for zone in plan.local.nofly:
        ax.add_patch(_patch(zone, facecolor="tab:red", edgecolor="darkred", alpha=0.6, lw=0.6))
    covered = patrol.coverage_after[-1] if patrol.sorties else 0.0
    ax.set_title(f"passes per {plan.settings.swath_m:g} m cell: {covered:.1%} of what the "
                 f"camera can reach seen")


def visit_grid(plan: Plan, patrol: Patrol) -> tuple[np.ma.MaskedArray, np.ndarray, np.ndarray]:
    """Visit counts on swath-sized cells (masked where the centre is not free), and the
    cells' corners in local metres (the grid frame is rotated, so the cells are too).
    """
    grid, size = plan.grid, plan.settings.swath_m
    nrows, ncols = swath_cells_shape(grid, size)
    counts = np.zeros((nrows, ncols), dtype=np.int64)
    for sortie in patrol.sorties:
        counts += legs_per_swath_cell(grid, sortie.uv, size)
    free = free_swath_cells(grid, size)
    edge_u = grid.origin_u + np.arange(ncols + 1) * size
    edge_v = grid.origin_v + np.arange(nrows + 1) * size
    mesh_u, mesh_v = np.meshgrid(edge_u, edge_v)
    corners_x, corners_y = grid.to_local(mesh_u, mesh_v)
    return np.ma.masked_array(counts, mask=~free), corners_x, corners_y


def add_scale_bar(ax) -> None:
    """A scale bar of a round length near a fifth of the axis width."""
    low, high = ax.get_xlim()
    target = (high - low) / 5.0
    magnitude = 10 ** math.floor(math.log10(target))
    length = max(step * magnitude for step in (1, 2, 5) if step * magnitude <= target)
    label = f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"
    ax.add_artist(AnchoredSizeBar(ax.transData, length, label, "lower right", pad=0.5,
                                  frameon=True, size_vertical=(high - low) / 200.0))


def add_degree_axes(ax, frame: LocalFrame) -> None:
    """Longitude ticks along the top edge and latitude ticks along the right edge.

    The local frame's x is east and y north (the planning grid's rotation is not drawn), so
    each edge's ticks can be exact for that edge: a top tick is the longitude of the point
    on the top edge below it. Written as ``plan`` and ``show`` write the field's centre."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    top = ax.secondary_xaxis("top", functions=edge_degrees(frame, "x", y1, (x0, x1)))
    top.xaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 5, 10]))
    top.xaxis.set_major_formatter(DegreeFormatter(longitude_text))
    top.set_xlabel("longitude along the top edge (WGS84)")
    right = ax.secondary_yaxis("right", functions=edge_degrees(frame, "y", x1, (y0, y1)))
    right.yaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 5, 10]))
    right.yaxis.set_major_formatter(DegreeFormatter(latitude_text))
    right.tick_params(labelrotation=90)
    for label in right.get_yticklabels():
        label.set_verticalalignment("center")
    right.set_ylabel("latitude along the right edge (WGS84)")


def edge_degrees(frame: LocalFrame, along: str, at: float, limits: tuple[float, float]
                 ) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """Local metres to degrees along one edge, and back: longitude along ``x`` at ``y = at``,
    or latitude along ``y`` at ``x = at``. Sampled over three times the axis so that the
    inverse, which the projection has no closed form for along a line, is a lookup too."""
    low, high = limits
    span = high - low
    metres = np.linspace(low - span, high + span, 601)
    fixed = np.full_like(metres, at)
    lon, lat = frame.to_geo(metres, fixed) if along == "x" else frame.to_geo(fixed, metres)
    degrees = lon if along == "x" else lat
    return (lambda m: np.interp(m, metres, degrees), lambda d: np.interp(d, degrees, metres))


class DegreeFormatter(Formatter):
    """Degree tick labels with as many decimals as the ticks' step needs (see
    :func:`degree_decimals`), written by ``text(value, decimals)``."""

    def __init__(self, text: Callable[[float, int], str]) -> None:
        self._text = text
        self._decimals = MAX_DEGREE_DECIMALS

    def set_locs(self, locs: Sequence[float]) -> None:
        """Choose the decimals for this set of ticks (matplotlib calls this before labels)."""
        super().set_locs(locs)
        self._decimals = degree_decimals(locs)

    def __call__(self, x: float, pos: int | None = None) -> str:
        """The label of the tick at ``x`` degrees."""
        return self._text(float(x), self._decimals)


def degree_decimals(ticks: Sequence[float]) -> int:
    """The fewest decimals that write every tick exactly: ticks sit on round steps, so a
    small field gets more decimals than a large one and neighbours never read the same."""
    scaled = np.asarray(ticks, float)
    for decimals in range(MAX_DEGREE_DECIMALS):
        if np.allclose(scaled * 10**decimals, np.round(scaled * 10**decimals), rtol=0,
                       atol=1e-6):
            return decimals
    return MAX_DEGREE_DECIMALS


def _stack(parts: list[np.ndarray]) -> np.ndarray:
    parts = [p for p in parts if len(p)]
    return np.concatenate(parts) if parts else np.zeros((0, 2, 2))


def _rect_xy(plan: Plan, rect: Rect) -> np.ndarray:
    u = np.array([rect.u0, rect.u1, rect.u1, rect.u0])
    v = np.array([rect.v0, rect.v0, rect.v1, rect.v1])
    return np.column_stack(plan.grid.to_local(u, v))


def _outline(ax, polygon, **style) -> None:
    """The boundary of a (multi)polygon as one line artist per ring."""
    label = style.pop("label", None)
    for k, ring in enumerate(_rings(polygon)):
        ax.plot(*np.asarray(ring.coords).T, label=label if k == 0 else None, **style)


def _patch(polygon, **style) -> PathPatch:
    """A (multi)polygon with holes as one patch."""
    vertices, codes = [], []
    for ring in _rings(polygon):
        coords = np.asarray(ring.coords)[:, :2]
        vertices.append(coords)
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(coords) - 2) + [MplPath.CLOSEPOLY]
    if not vertices:
        return PathPatch(MplPath(np.zeros((1, 2))), **style)
    return PathPatch(MplPath(np.concatenate(vertices), codes), **style)


def _rings(polygon) -> list:
    parts = shapely.get_parts(polygon)
    rings = []
    for part in parts:
        if part.is_empty or part.geom_type != "Polygon":
            continue
        rings.append(part.exterior)
        rings.extend(part.interiors)
    return rings
