import json

import pytest

from chaosmission.core.errors import FieldError
from chaosmission.core.items import MissionBundle, degrees_to_e7
from chaosmission.mission.build import MissionSettings, build_mission
from chaosmission.mission.sortie_geojson import read_sortie_geojson, write_sortie_geojson

HOME = (47.3977507, 8.5456075, 488.9)
WAYPOINTS = [(47.3977711, 8.5466122), (47.3982738, 8.5466053), (47.3982784, 8.5456082)]
HOME_LATLON = (degrees_to_e7(HOME[0]) / 1e7, degrees_to_e7(HOME[1]) / 1e7)


def bundle_for(firmware, end):
    mission = build_mission(WAYPOINTS, HOME, MissionSettings(firmware=firmware, end=end))
    return MissionBundle(mission, (), (), firmware, HOME)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize(
    ("end", "tail"),
    [("land", [HOME_LATLON]), ("rtl", [HOME_LATLON]), ("loiter", [WAYPOINTS[-1]])],
)
def test_round_trip_gives_flown_path_and_properties(tmp_path, firmware, end, tail):
    bundle = bundle_for(firmware, end)
    path = write_sortie_geojson(bundle, tmp_path / "sortie_3.geojson", sortie=3, length_m=812.5,
                                flight_time_s=301.26, coverage_added=0.25, coverage_after=0.75)
    track = read_sortie_geojson(path)
    assert track.positions == (HOME_LATLON, *WAYPOINTS, *tail)
    assert (track.sortie, track.length_m, track.flight_time_s, track.items) == (
        3, 812.5, 301.3, len(bundle.mission))


def test_geojson_is_lon_lat_feature_collection(tmp_path):
    path = write_sortie_geojson(bundle_for("px4", "land"), tmp_path / "s.geojson", 1, 10.0, 60.0,
                                0.4, 0.4)
    data = json.loads(path.read_text())
    assert data["type"] == "FeatureCollection"
    (feature,) = data["features"]
    assert feature["geometry"]["type"] == "LineString"
    assert feature["geometry"]["coordinates"][1] == [WAYPOINTS[0][1], WAYPOINTS[0][0]]
    assert feature["properties"] == {"sortie": 1, "length_m": 10.0, "flight_time_s": 60.0,
                                     "items": 6, "coverage_added": 0.4, "coverage_after": 0.4}


def test_bad_files_are_one_line_errors(tmp_path):
    path = tmp_path / "bad.geojson"
    path.write_text('{"type": "FeatureCollection", "features": []}')
    with pytest.raises(FieldError, match="one sortie feature"):
        read_sortie_geojson(path)
    path.write_text("nope")
    with pytest.raises(FieldError, match="not a JSON text") as err:
        read_sortie_geojson(path)
    assert "\n" not in str(err.value)
