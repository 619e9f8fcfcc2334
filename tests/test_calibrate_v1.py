"""scripts/calibrate_v1.py: the headroom measurement of uav_fleet_v1, on a tiny budget."""

from __future__ import annotations

import json

import pytest
from script_modules import load_script


def test_calibration_writes_screening_picks_and_report(tmp_path, monkeypatch, capsys):
    cal = load_script("calibrate_v1")
    monkeypatch.setattr(cal, "FLEET_SIZES", (4, 8))
    monkeypatch.setattr(cal, "CANDIDATES", {"placeholder": {}, "costly": {"repair_cost": 5000.0}})
    monkeypatch.setattr(cal, "FAMILIES", {"wear_aware+life": ("", (6, 10)),
                                          "oracle+life": ("", (6, 10))})  # fmt: skip
    out = tmp_path / "cal.json"
    cal.main(["--out", str(out), "--episodes", "4", "--tune-episodes", "3"])
    doc = json.loads(out.read_text())
    assert set(doc["scenarios"]) == {"attrition", "repair", "maintenance"}
    tried = doc["scenarios"]["maintenance"]
    assert set(tried) == {"placeholder", "costly"}
    chosen = doc["chosen"]["maintenance"]
    assert "report" in tried[chosen] and all(
        "report" not in v for k, v in tried.items() if k != chosen
    )
    assert tried["costly"]["params"]["repair_cost"] == 5000.0
    assert set(tried[chosen]["tuned_knobs"]) == {"wear_aware+life", "oracle+life"}
    r8 = tried[chosen]["report"]["8"]
    assert r8["ceiling"].startswith("oracle") and not r8["best"].startswith("oracle")
    assert doc["goal"]["goal_met"] in (True, False)
    printed = capsys.readouterr().out
    assert "| maintenance | " + chosen + " | 8 |" in printed  # the table of the report
    assert printed.count("| maintenance | ") == 2 + 4  # report rows + screening rows
    with pytest.raises(SystemExit):  # never overwritten silently
        cal.main(["--out", str(out), "--episodes", "4"])
    with pytest.raises(SystemExit):
        cal.main(["--out", str(tmp_path / "b.json"), "--tune-seed", "0"])
    assert "reporting seed" in capsys.readouterr().err


def test_the_calibration_table_names_a_file_it_cannot_read(tmp_path, capsys):
    cal = load_script("calibrate_v1")
    cases = {"not JSON": ("{\"scenarios\": ", "is not JSON"),
             "a list": ("[1, 2]", "is not a calibration of scripts/calibrate_v1.py"),
             "no scenarios": ("{}", "is not a calibration of scripts/calibrate_v1.py"),
             "wrong entries": ('{"scenarios": {"repair": {"x": {"report": {"8": 1}}}}}',
                               "is not a calibration of scripts/calibrate_v1.py")}  # fmt: skip
    for name, (text, words) in cases.items():
        path = tmp_path / f"{name}.json"
        path.write_text(text)
        with pytest.raises(SystemExit) as exit_:
            cal.main(["--out", str(path), "--table"])
        assert exit_.value.code == 2, name
        err = capsys.readouterr().err
        assert str(path) in err and words in err, (name, err)
