"""A recorded unit's real sEMG: the shipped box-lift biceps channel, scaled, as the MVC, the
unassisted and the assisted trials (CSV and C3D), through the twin's pipeline."""

from __future__ import annotations

import json
import shutil

import pytest

from exoadapt.errors import InputError
from exoadapt.paths import RESOURCES_DIR
from exoadapt.physiology import emg
from exoadapt.subjects.recorded_physiology import emg_files, has_emg, recorded_semg

BOX_LIFT = RESOURCES_DIR / "emg_mocap_pyomeca_boxlift"
CHANNEL = "EMG4"  # the box lift's biceps electrode


def _write_vicon_csv(path, values, rate_hz):
    """A Nexus CSV export's Devices block with one channel."""
    lines = ["Devices", f"{rate_hz:g}", ",,Delsys", f"Frame,Sub Frame,{CHANNEL}", ",,V"]
    lines += [f"{k // 10 + 1},{k % 10},{v:.9g}" for k, v in enumerate(values)]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def unit(tmp_path_factory):
    real = emg.read_emg_csv(BOX_LIFT / "analogs.csv", CHANNEL)
    folder = tmp_path_factory.mktemp("S01") / "dumbbell_lift"
    arm = folder / "emg" / "right"
    arm.mkdir(parents=True)
    _write_vicon_csv(arm / "mvc.csv", 3.0 * real.values, real.rate_hz)
    _write_vicon_csv(arm / "unassisted_1.csv", real.values, real.rate_hz)
    shutil.copy(BOX_LIFT / "markers_analogs.c3d", arm / "unassisted_2.c3d")  # the same samples
    for label in ("assisted_1", "assisted_2"):
        _write_vicon_csv(arm / f"{label}.csv", 0.7 * real.values, real.rate_hz)
    return folder


def test_a_known_reduction_of_real_semg_is_recovered(unit, tmp_path):
    labels = ["assisted_1", "assisted_2"]
    assert has_emg(unit, ["right"]) and not has_emg(unit, ["right", "left"])
    assert len(emg_files(unit, ["right"], labels)) == 5
    summary = recorded_semg(
        unit, "S01", "dumbbell_lift", 4, ["right"], labels, CHANNEL, tmp_path / "physiology"
    )
    assert summary["simulated"] is False
    right = summary["per_arm"]["right"]
    # Every step of the pipeline is linear in the signal's scale: 0.7 x the signal is a 30 %
    # lower envelope; the C3D holds the CSV's samples (to its float precision).
    assert [p["semg"]["BRD"]["reduction_pct"] for p in right["pairs"]] == pytest.approx(
        [30.0, 30.0], abs=1e-3
    )
    unassisted = [p["semg"]["BRD"]["unassisted"] for p in right["pairs"]]
    assert unassisted[0] == pytest.approx(unassisted[1], rel=1e-4)
    assert 0.0 < unassisted[0] < 1 / 3  # normalised to an MVC three times as strong
    assert right["measures"]["semg_BRD"]["pairs"] == 2
    written = json.loads((tmp_path / "physiology/physiology.json").read_text())
    assert written["channel"] == CHANNEL


def test_a_missing_session_or_channel_is_named(unit, tmp_path):
    with pytest.raises(InputError, match=r"emg/right/assisted_3\.csv or emg/right/assisted_3\.c3d"):
        emg_files(unit, ["right"], ["assisted_3"])
    with pytest.raises(InputError, match="BRD"):
        recorded_semg(unit, "S01", "dumbbell_lift", 4, ["right"], ["assisted_1"], "BRD", tmp_path)
