"""KML / KMZ fields and QGroundControl plans whose area is a Survey or Corridor Scan."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
import shapely
from shapely.geometry import Polygon

from chaosmission.cli.main import main
from chaosmission.core.errors import FieldError
from chaosmission.field.projection import LocalFrame
from chaosmission.field.reader import load_field
from tests.conftest import MISSIONS, SAMPLES

FARM = MISSIONS / "farm.geojson"
FEATURES = json.loads(FARM.read_text())["features"]
KML_HEAD = '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'


def _coordinates(positions) -> str:
    return " ".join(",".join(repr(v) for v in position) for position in positions)


def _geometry(geometry: dict) -> str:
    if geometry["type"] == "Point":
        position = _coordinates([geometry["coordinates"]])
        return f"<Point><coordinates>{position}</coordinates></Point>"
    outer, *inner = geometry["coordinates"]
    rings = f"<outerBoundaryIs><LinearRing><coordinates>{_coordinates(outer)}</coordinates>" \
            "</LinearRing></outerBoundaryIs>"
    rings += "".join(f"<innerBoundaryIs><LinearRing><coordinates>{_coordinates(r)}"
                     "</coordinates></LinearRing></innerBoundaryIs>" for r in inner)
    return f"<Polygon>{rings}</Polygon>"


def _placemark(name: str | None, geometry: dict, role: str | None = None,
               simple: bool = False) -> str:
    named = f"<name>{name}</name>" if name else ""
    data = ""
    if role and simple:
        data = ("<ExtendedData><SchemaData schemaUrl=\"#s\"><SimpleData name=\"role\">"
                f"{role}</SimpleData></SchemaData></ExtendedData>")
    elif role:
        data = f'<ExtendedData><Data name="role"><value>{role}</value></Data></ExtendedData>'
    return f"<Placemark>{named}{data}{_geometry(geometry)}</Placemark>"


def _kml(tmp_path: Path, placemarks: list[str], name: str = "field.kml") -> Path:
    path = tmp_path / name
    path.write_text(f"{KML_HEAD}<Document><Folder>{''.join(placemarks)}</Folder>"
                    "</Document></kml>\n")
    return path


def _farm_kml(tmp_path: Path, simple: bool = False) -> Path:
    return _kml(tmp_path, [_placemark(f["properties"].get("name"), f["geometry"],
                                      f["properties"]["role"], simple) for f in FEATURES])


def test_the_same_field_in_kml_plans_the_same_mission_items(tmp_path, capsys):
    kml = _farm_kml(tmp_path)
    seed = ["--seed", str(2 ** 100 + 1), "--n1", "60", "--until-coverage", "0.3", "--quiet"]
    assert main(["plan", str(FARM), "--out", str(tmp_path / "g"), *seed]) == 0
    assert main(["plan", str(kml), "--out", str(tmp_path / "k"), *seed]) == 0
    plans = sorted(p.name for p in (tmp_path / "g").glob("sortie-*"))
    assert plans and plans == sorted(p.name for p in (tmp_path / "k").glob("sortie-*"))
    for name in plans:
        assert (tmp_path / "g" / name).read_bytes() == (tmp_path / "k" / name).read_bytes()
    g, k = (json.loads((tmp_path / d / "path.geojson").read_text()) for d in ("g", "k"))
    assert g == k


def _same_field(a, b) -> None:
    assert a.geofence.equals_exact(b.geofence, 0) and a.home == b.home
    assert len(a.nofly) == len(b.nofly)
    assert all(x.equals_exact(y, 0) for x, y in zip(a.nofly, b.nofly, strict=True))


def test_kmz_and_simple_data_roles_read_as_the_kml(tmp_path):
    kml = _farm_kml(tmp_path, simple=True)
    kmz = tmp_path / "field.kmz"
    with zipfile.ZipFile(kmz, "w") as archive:
        archive.writestr("doc.kml", kml.read_bytes())
        archive.writestr("files/icon.png", b"\x89PNG")
    _same_field(load_field(kmz), load_field(FARM))
    _same_field(load_field(kml), load_field(FARM))


def _polygon(ring) -> dict:
    return {"type": "Polygon", "coordinates": [ring]}


FENCE = FEATURES[0]["geometry"]
ZONES = [f["geometry"] for f in FEATURES if f["properties"]["role"] == "nofly"]
HOME = next(f["geometry"] for f in FEATURES if f["properties"]["role"] == "home")


def test_without_roles_the_largest_polygon_is_the_fence_and_those_inside_no_fly(tmp_path):
    kml = _kml(tmp_path, [_placemark("pond", ZONES[0]), _placemark("field", FENCE),
                          *(_placemark(None, z) for z in ZONES[1:]),
                          _placemark("take-off", HOME)])
    field = load_field(kml)
    farm = load_field(FARM)
    assert field.geofence.equals_exact(farm.geofence, 0) and field.home is None
    assert sorted(z.area for z in field.nofly) == sorted(z.area for z in farm.nofly)
    assert field.notes == ("left out 1 point(s) not named home (QGroundControl's KML export "
                           "writes one per waypoint); name the take-off point home to use it",)


def test_a_point_named_home_is_home(tmp_path):
    kml = _kml(tmp_path, [_placemark("field", FENCE, "geofence"), _placemark("Home", HOME)])
    assert load_field(kml).home == tuple(HOME["coordinates"][:2])


def _square(lon: float, lat: float, half: float = 0.0002) -> dict:
    return _polygon([[lon - half, lat - half], [lon + half, lat - half],
                     [lon + half, lat + half], [lon - half, lat + half]])


@pytest.mark.parametrize(("dlon", "how"), [(0.0, "crosses"), (0.02, "lies outside")])
def test_a_nameless_polygon_across_or_outside_the_fence_is_refused(tmp_path, dlon, how):
    corner = FENCE["coordinates"][0][0]
    barn = _square(corner[0] + dlon, corner[1])  # on the fence's first vertex, or far east
    kml = _kml(tmp_path, [_placemark("field", FENCE), _placemark("shed", barn)])
    with pytest.raises(FieldError) as error:
        load_field(kml)
    assert str(error.value) == (
        f'{kml}: Placemark 1 ("shed"): a polygon without a role that {how} the geofence '
        '(Placemark 0 ("field"), the largest polygon) could be either; name it (or give it the '
        "ExtendedData role) geofence or nofly")


def test_qgroundcontrol_s_kml_export_points_and_path_are_left_out_and_said(tmp_path, capsys):
    ring = FENCE["coordinates"][0]
    line = (f"<Placemark><name>Flight path</name><LineString><coordinates>"
            f"{_coordinates(ring[:3])}</coordinates></LineString></Placemark>")
    points = [_placemark(str(k), {"type": "Point", "coordinates": p}) for k, p in
              enumerate(ring[:3], start=1)]
    kml = _kml(tmp_path, [line, *points, _placemark("Survey", FENCE)])
    out = tmp_path / "o"
    assert main(["plan", str(kml), "--out", str(out), "--n1", "40", "--until-coverage",
                 "0.3"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert (f"{kml}: left out 3 point(s) not named home (QGroundControl's KML export writes "
            "one per waypoint); name the take-off point home to use it") in text
    assert f"{kml}: left out 1 line(s) (a flight path is not part of a field)" in text


def test_a_bad_vertex_is_named_by_placemark_ring_and_vertex(tmp_path):
    ring = [list(p) for p in ZONES[0]["coordinates"][0]]
    ring[2][0] = 200.0
    kml = _kml(tmp_path, [_placemark("field", FENCE, "geofence"),
                          _placemark("Pond", _polygon(ring), "nofly")])
    with pytest.raises(FieldError) as error:
        load_field(kml)
    assert str(error.value) == (f'{kml}: Placemark 1 ("Pond"), exterior ring, vertex 2: '
                                "longitude 200 is outside ±180")


@pytest.mark.parametrize(("text", "problem"), [
    (f'{KML_HEAD}<Document><Placemark>', "not KML: XML error at line 2, column "),
    ('<?xml version="1.0"?><!DOCTYPE kml [<!ENTITY a "b">]><kml/>',
     "not read: a KML file has no document type declaration (<!DOCTYPE or <!ENTITY)"),
    (f"{KML_HEAD}<Document></Document></kml>", "no geofence: the KML holds no polygon"),
])
def test_broken_kml_is_one_line_naming_the_file(tmp_path, text, problem):
    path = tmp_path / "bad.kml"
    path.write_text(text)
    with pytest.raises(FieldError) as error:
        load_field(path)
    assert str(error.value).startswith(f"{path}: {problem}")


# -- QGroundControl plans with a Survey or a Corridor Scan ------------------------------------


def _sample_with_survey() -> dict:
    path = SAMPLES / "mavsdk_qgroundcontrol_sample_with_survey.plan"
    if not path.exists():
        pytest.skip(f"sample {path.name} not available in {SAMPLES}")
    return json.loads(path.read_text())


def _survey(plan: dict) -> dict:
    return next(i for i in plan["mission"]["items"] if i.get("complexItemType") == "survey")


def test_a_survey_polygon_is_the_fence(tmp_path, capsys):
    plan = _sample_with_survey()
    survey = _survey(plan)
    lat = sum(p[0] for p in survey["polygon"]) / 4
    lon = sum(p[1] for p in survey["polygon"]) / 4
    plan["mission"]["plannedHomePosition"][:2] = [lat, lon]
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(plan))
    field = load_field(path)
    assert field.geofence.equals(Polygon([(lon_, lat_) for lat_, lon_ in survey["polygon"]]))
    assert field.notes == ("the geofence is the Survey area of mission item 1",)
    assert main(["plan", str(path), "--out", str(tmp_path / "o"), "--n1", "40",
                 "--fence-margin-m", "2"]) == 0
    assert f"{path}: the geofence is the Survey area of mission item 1" in (
        capsys.readouterr().out.splitlines())


def test_the_sample_s_home_outside_its_survey_is_refused_with_the_way_out(tmp_path, capsys):
    plan = _sample_with_survey()
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(plan))
    assert main(["plan", str(path), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (
        f"chaosmission: {path}: mission.plannedHomePosition: home (8.5451496, 47.3980178) is "
        "45 m outside the geofence, the Survey area of mission item 1; move the planned home "
        "into it, or draw an inclusion fence around both\n")


def test_an_inclusion_fence_wins_over_the_survey_and_it_is_said(tmp_path):
    plan = _sample_with_survey()
    home = plan["mission"]["plannedHomePosition"]
    box = [[home[0] - 0.001, home[1] - 0.001], [home[0] - 0.001, home[1] + 0.002],
           [home[0] + 0.001, home[1] + 0.002], [home[0] + 0.001, home[1] - 0.001]]
    hole = [[home[0] - 0.0008, home[1] + 0.001], [home[0] - 0.0008, home[1] + 0.0012],
            [home[0] - 0.0006, home[1] + 0.0012]]
    plan["geoFence"]["polygons"] = [{"inclusion": True, "polygon": box, "version": 1},
                                    {"inclusion": False, "polygon": hole, "version": 1}]
    path = tmp_path / "fenced.plan"
    path.write_text(json.dumps(plan))
    field = load_field(path)
    assert field.geofence.equals(Polygon([(lon, lat) for lat, lon in box]))
    assert len(field.nofly) == 1
    assert field.notes == ("the plan's inclusion fence (geoFence polygon 0) is the geofence; "
                           "the Survey area of mission item 1 is not used",)


def test_a_corridor_scan_is_its_polyline_widened_by_its_width(tmp_path):
    frame = LocalFrame(8.5456, 47.3977)
    lon, lat = frame.to_geo([0.0, 300.0, 300.0], [0.0, 0.0, 200.0])
    corridor = {"type": "ComplexItem", "complexItemType": "CorridorScan", "CorridorWidth": 40,
                "polyline": [[float(a), float(o)] for a, o in zip(lat, lon, strict=True)]}
    home_lon, home_lat = frame.to_geo(150.0, 0.0)
    plan = {"fileType": "Plan", "version": 1, "geoFence": {"version": 2, "polygons": []},
            "mission": {"version": 2, "items": [corridor],
                        "plannedHomePosition": [float(home_lat), float(home_lon), 400.0]}}
    path = tmp_path / "corridor.plan"
    path.write_text(json.dumps(plan))
    field = load_field(path)
    area = frame.geometry_to_local(field.geofence)
    expected = shapely.LineString([(0, 0), (300, 0), (300, 200)]).buffer(
        20, cap_style="flat", join_style="mitre")
    assert area.symmetric_difference(expected).area < 0.5  # m2, of 20 000
    assert field.notes == ("the geofence is the Corridor Scan of mission item 0",)
