"""Shared fixtures: canonical fields (the paper's case in exact local metres, a fence with
a hole, a rotated rectangle) and a hypothesis strategy for random fields with no-fly zones."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import strategies as st

from chaosmission.field.projection import LocalField, LocalFrame

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
SAMPLES = REPO.parent / "shared" / "samples"

# The paper's workplace: 10 x 10 units with a 4 x 4 obstacle at (3, 3); 1 unit = 10 m.
PAPER_FRAME = LocalFrame(8.552, 47.401)
PAPER_FIELD = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100),
                         (shapely.box(30, 30, 70, 70),), None)


@pytest.fixture
def paper_field() -> LocalField:
    return PAPER_FIELD


def run_fresh(code: str) -> str:
    """Run ``code`` in a fresh interpreter at the repository's top; its stdout. Work is
    only forked from a process with one thread (chaosmission.core.forked), and the test session
    has others (the mock vehicles' servers)."""
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def rotated_rectangle(width: float, height: float, angle_deg: float) -> shapely.Polygon:
    return shapely.affinity.rotate(shapely.box(0, 0, width, height), angle_deg, origin=(0, 0))


@st.composite
def random_fields(draw, size: float = 200.0) -> LocalField:
    """A random fence (rectangle, rotated rectangle or concave polygon) with 0-5 no-fly
    zones, each an axis-aligned rectangle, a rotated rectangle or a random polygon."""
    kind = draw(st.sampled_from(["box", "rotated", "concave"]))
    if kind == "box":
        fence = shapely.box(0, 0, size, draw(st.floats(size * 0.4, size)))
    elif kind == "rotated":
        fence = rotated_rectangle(size, size * 0.6, draw(st.floats(-80, 80)))
    else:
        n = draw(st.integers(5, 10))
        angles = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=n,
                                                max_size=n, unique=True))))
        radii = np.array(draw(st.lists(st.floats(size * 0.35, size * 0.6), min_size=n,
                                       max_size=n)))
        fence = shapely.Polygon(np.column_stack([radii * np.cos(angles),
                                                 radii * np.sin(angles)])).buffer(0)
        if not isinstance(fence, shapely.Polygon) or fence.area < size * size * 0.1:
            fence = shapely.box(0, 0, size, size)
    zones = []
    minx, miny, maxx, maxy = fence.bounds
    for _ in range(draw(st.integers(0, 5))):
        cx = draw(st.floats(minx, maxx))
        cy = draw(st.floats(miny, maxy))
        w = draw(st.floats(5, size * 0.25))
        h = draw(st.floats(5, size * 0.25))
        shape = draw(st.sampled_from(["rect", "rotated", "polygon"]))
        zone = shapely.box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
        if shape == "rotated":
            zone = shapely.affinity.rotate(zone, draw(st.floats(0, 90)))
        elif shape == "polygon":
            zone = shapely.Point(cx, cy).buffer(w / 2, quad_segs=2)
        zones.append(zone)
    return LocalField(PAPER_FRAME, fence, tuple(zones), None)
