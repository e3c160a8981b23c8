"""Scenario files are data: every bad input gets one clear line, exit status 2, and nothing is written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from runner.cli import main
from runner.config import ConfigError
from runner.scenario import MANEUVERS, load_scenario, swing_file

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
GOOD = """\
name: t1
aircraft: f16
start: {lat_deg: 40, lon_deg: 116, alt_m: 6000, tas_mps: 250, heading_deg: 30, date: 2026-06-15}
segments:
  - {type: cruise, duration_s: 10}
  - type: level_turn
    bank_deg: 60
    duration_s: 10
"""


def _write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_validate(path, capsys):
    assert main(["validate", str(path)]) == 0
    assert "ok" in capsys.readouterr().out


# (document text, expected fragment of the one-line message: the line and the key path)
BAD = [
    (GOOD.replace("bank_deg: 60", "bank_deg: 95"), r":7: segments\[1\]\.bank_deg: 95 is out of range; allowed <= 85"),
    (GOOD.replace("duration_s: 10}", "duration_s: -5}"),
     r":5: segments\[0\]\.duration_s: -5 is out of range; allowed > 0"),
    (GOOD.replace("type: cruise", "type: cobra"),
     r":5: segments\[0\]\.type: 'cobra' is not allowed; allowed: cruise, level_turn"),
    (GOOD.replace("aircraft: f16", "aircraft: mig29"), r":2: aircraft: unknown aircraft 'mig29'; allowed: f16"),
    (GOOD.replace("bank_deg: 60", "bank_deg: sixty"), r":7: segments\[1\]\.bank_deg: 'sixty'"),
    (GOOD.replace("name: t1", "name: t1\nwind: 3"), r":2: wind: unknown key"),
    (GOOD.replace("bank_deg: 60", "bank_dg: 60"), r":7: segments\[1\]\.bank_dg: unknown key"),
    (GOOD.replace("date: 2026-06-15", "date: 2031-06-15"), r":3: start: date must be within"),
    (GOOD.replace("name: t1", "name: ../../etc"), r":1: name: "),
    (GOOD.replace("segments:", "segments: !!python/object:os.system\n"), r"tag .* is not allowed"),
    ("name: [unclosed\n", r":\d+: malformed YAML"),
    ("- just\n- a list\n", r":1: \(document\): expected a mapping"),
    (GOOD + "name: again\n", r":9: name: duplicate key"),
    (GOOD.replace("    bank_deg: 60\n", ""), r"give exactly one of bank_deg"),
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: loop, g: 12}"), r"segments\[0\]\.g: 12"),
    ("", r"expected exactly one YAML document"),
    # the sensors block is checked when the scenario is read, not after the flight
    (GOOD.replace("name: t1", "name: t1\nsensors: {gyro_foo: 1}"), r":2: sensors\.gyro_foo: unknown key"),
    (GOOD.replace("name: t1", "name: t1\nsensors:\n  imu_rate_hz: fast"), r":3: sensors\.imu_rate_hz: 'fast'"),
    (GOOD.replace("name: t1", "name: t1\nsensors: [1, 2]"), r":2: sensors: "),
    (GOOD.replace("name: t1", "name: t1\nsensors: {imu_rate_hz: true}"), r":2: sensors\.imu_rate_hz: True: Input"),
    (GOOD.replace("name: t1", "name: t1\nsensors: {imu_rate_hz: '200'}"), r":2: sensors\.imu_rate_hz: '200': Input"),
    # the ahrs block (what the filter assumes) likewise, with the closest field for a misspelt key
    (GOOD.replace("name: t1", "name: t1\nahrs: {maneuver_sigma_bsae_mps2: 0.01}"),
     r":2: ahrs\.maneuver_sigma_bsae_mps2: unknown key; did you mean 'maneuver_sigma_base_mps2'\?"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {zzz: 1}"), r":2: ahrs\.zzz: unknown key; allowed: a field of ahrs"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {filter_rate_hz: 0}"), r":2: ahrs\.filter_rate_hz: 0 is out of range"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {accel_noise_mps2: -0.1}"), r"accel_noise_mps2: -0\.1 is out of"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {mag_measurement: magnetic}"),
     r"ahrs\.mag_measurement: 'magnetic' is not allowed; allowed: 'heading' or 'vector'"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {heading_floor_deg: .nan}"), r"ahrs\.heading_floor_deg: .*finite"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {heading_floor_deg: '0.1'}"), r"ahrs\.heading_floor_deg: '0\.1'"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {heading_floor_deg: null}"), r"ahrs\.heading_floor_deg: None: Input"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {lever_arm_m: null}"), r"ahrs\.lever_arm_m: None: Input"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {filter_rate_hz: 400}"),
     r":2: ahrs\.filter_rate_hz: 400 Hz is above the IMU rate \(200 Hz\); allowed: up to the IMU rate"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {mag_latency_s: 25}"),
     r":2: ahrs\.mag_latency_s: 25 s is 5000 IMU samples at 200\.0 Hz; allowed: up to 4095"),
    # JSBSim takes a turbulence seed of 0 for 1: two seeds that fly the same field are refused, not averaged
    (GOOD.replace("name: t1", "name: t1\natmosphere: {turbulence: {severity: light, seed: 0}}"),
     r":2: atmosphere\.turbulence\.seed: 0 is out of range; allowed >= 1"),
    (GOOD.replace("tas_mps: 250", "tas_mps: 50"),
     r":3: start\.tas_mps: 50(\.0)? is too slow for an airborne start; allowed >= 100"),
    # what run refuses, validate refuses: gate names, the swing file, seeds numpy and runs.parquet take
    (GOOD + "gates: {tilt_rms_p95_degg: 1.0}\n", r":9: gates: unknown gate 'tilt_rms_p95_degg'; a gate is a metric"),
    (GOOD + "gates: {roll_rms_p95_deg: .nan}\n", r":9: gates: roll_rms_p95_deg: the limit must be a finite number"),
    # a limit is finite and within what its metric can be, a bare one only where a direction is better
    (GOOD + "gates: {roll_rms_p95_deg: .inf}\n",
     r":9: gates: roll_rms_p95_deg: the limit must be a finite number, got inf; allowed: a finite number >= 0"),
    (GOOD + "gates: {roll_rms_p95_deg: -1}\n",
     r":9: gates: roll_rms_p95_deg: the limit -1 is outside what roll_rms_deg can be; allowed: a finite number >= 0"),
    (GOOD + "gates: {nees_frac_inside_p50: 1.5}\n", r":9: gates: nees_frac_inside_p50: the limit 1.5 is outside .*"
                                                    r"allowed: a number from 0 to 1"),
    (GOOD + "gates: {nees_mean_p50: 3}\n", r":9: gates: nees_mean_p50: nees_mean has no better direction, .*allowed: "
                                           r"\{min: x\}, \{max: x\} or both"),
    (GOOD + "gates: {nees_mean_p50: {min: 3.5, max: 2.5}}\n", r":9: gates: nees_mean_p50: min 3.5 is above max 2.5"),
    (GOOD + "gates: {roll_rms_p95_deg: {below: 1}}\n", r":9: gates: roll_rms_p95_deg: a limit mapping takes the keys "
                                                       r"min and/or max, got 'below'"),
    # a key with a newline is shown as its repr: the message stays one line
    (GOOD + 'gates: {roll_rms_p95_deg: {"mi\\nn": 1}}\n', r":9: gates: roll_rms_p95_deg: a limit mapping takes the "
                                                         r"keys min and/or max, got 'mi\\nn'; allowed"),
    (GOOD + "gates: {nees_frac_inside_min: {min: true}}\n",
     r":9: gates: nees_frac_inside_min\.min: the limit must be a finite number, got True"),
    # the rates the sensor synthesis needs: run used to end in a traceback after the flight
    (GOOD.replace("name: t1", "name: t1\nrates: {sim_hz: 100}"),
     r":2: rates\.sim_hz: 100 Hz is below the IMU rate sensors\.imu_rate_hz 200 Hz; allowed >= 200"),
    (GOOD.replace("name: t1", "name: t1\nsensors: {imu_rate_hz: 1000}"),
     r":2: sensors\.imu_rate_hz: 1000 Hz is above the simulation rate rates\.sim_hz 800 Hz; allowed <= 800"),
    (GOOD.replace("name: t1", "name: t1\nsensors:\n  mag: {rate_hz: 400}"),
     r":3: sensors\.mag\.rate_hz: 400 Hz is above the IMU rate sensors\.imu_rate_hz 200 Hz; allowed <= 200"),
    (GOOD.replace("name: t1", "name: t1\nsensors: {airdata: {rate_hz: 400}}"),
     r":2: sensors\.airdata\.rate_hz: 400 Hz"),
    # a segment's targets against the envelope, as the start already was
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: cruise, duration_s: 10, alt_m: 500}"),
     r":5: segments\[0\]\.alt_m: 500(\.0)? is below the f16 floor altitude; allowed >= 1000"),
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: cruise, duration_s: 10, tas_mps: 70}"),
     r":5: segments\[0\]\.tas_mps: 70(\.0)? is below the f16 minimum airspeed; allowed >= 80"),
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: speed_change, tas_mps: 70}"),
     r":5: segments\[0\]\.tas_mps: 70(\.0)? is below the f16 minimum airspeed; allowed >= 80"),
    # the messages say what is allowed: the keys of the segment, a misspelt key before the key it misses,
    # the length of a tuple; a quoted number stays text, a quoted date that is none is named
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: loop, gg: 5}"),
     r":5: segments\[0\]\.gg: unknown key; did you mean 'g'\? allowed: g, label, type$"),
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: loop, zz: 5}"),
     r":5: segments\[0\]\.zz: unknown key; allowed: g, label, type$"),
    (GOOD.replace("{type: cruise, duration_s: 10}", "{type: cruise, duraton_s: 10}"),
     r":5: segments\[0\]\.duraton_s: unknown key; did you mean 'duration_s'\? allowed: alt_m, duration_s, "),
    (GOOD.replace("lat_deg: 40", "lat_dg: 40"), r":3: start\.lat_dg: unknown key; did you mean 'lat_deg'\?"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {lever_arm_m: [7.1, 0]}"),
     r":2: ahrs\.lever_arm_m: 2 numbers given; allowed: exactly 3 numbers$"),
    (GOOD.replace("name: t1", "name: t1\nahrs: {lever_arm_m: [7.1, 0, 0, 1]}"),
     r":2: ahrs\.lever_arm_m: 4 numbers given; allowed: exactly 3 numbers$"),
    (GOOD.replace("duration_s: 10}", "duration_s: '6e2'}"), r":5: segments\[0\]\.duration_s: '6e2': Input should be"),
    (GOOD.replace("date: 2026-06-15", "date: '2026-13-15'"),
     r":3: start\.date: '2026-13-15' is not a date; allowed: YYYY-MM-DD"),
    # a compass swing starts at the heading the aircraft stands at
    ((SCENARIOS / "swing.yaml").read_text().replace("heading_deg: 352.5, date", "heading_deg: 10, date"),
     r":14: segments\[0\]\.start_heading_deg: 352\.5 differs from start\.heading_deg 10 \(line 8\); allowed: 10"),
    (GOOD + "monte_carlo: {seeds: 1, first_seed: 9223372036854775808}\n",
     r":9: monte_carlo\.first_seed: 9223372036854775808 is out of range; allowed <= 9223372036854775807"),
    (GOOD + "monte_carlo: {seeds: 2, first_seed: 9223372036854775807}\n",
     r":9: monte_carlo: the last seed, first_seed \+ seeds - 1 = 9223372036854775808, is above the largest seed; "
     r"allowed: first_seed <= 9223372036854775806"),
]


# the scenario's own swing choice: validate and a plain run refuse these; fly, sense and run --swing do not use it
# (test_the_swing_choice_is_checked_only_where_the_scenario_makes_it)
BAD_SWING_CHOICE = [
    (GOOD + "swing: none\ngates: {swing_max_relative_max_deg: 1.0}\n",
     r":10: gates: unknown gate 'swing_max_relative_max_deg'"),  # no swing, no swing metrics
    (GOOD + "swing: nothere.yaml\n", r":9: swing: nothere.yaml: no such scenario file .*; allowed: a scenario of "
                                     r"ground_swing segments"),
    (GOOD + "swing: demo.yaml\n", r":9: swing: demo.yaml: \S*scenarios/demo.yaml is not a compass swing; allowed: a "
                                  r"scenario of ground_swing segments"),
    # the scenario's unit senses the swing too: the default swing's 800 Hz truth cannot feed a 1000 Hz IMU
    (GOOD + "rates: {sim_hz: 2000}\nsensors: {imu_rate_hz: 1000}\n",
     r":10: sensors\.imu_rate_hz: 1000 Hz is above the simulation rate of the swing \S*scenarios/swing\.yaml "
     r"\(rates\.sim_hz 800 Hz\)"),
]


@pytest.mark.parametrize("text,pattern", BAD_SWING_CHOICE, ids=[f"swing{i}" for i in range(len(BAD_SWING_CHOICE))])
def test_a_bad_swing_choice_is_one_clear_line(tmp_path, capsys, text, pattern):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path, check_swing=True)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path)) and re.search(pattern, msg), msg
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(pattern, err[0])


@pytest.mark.parametrize("text,pattern", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_input_is_one_clear_line(tmp_path, capsys, text, pattern):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    assert re.search(pattern, msg), msg
    # the command line: exit 2, one line on stderr, nothing written
    results = tmp_path / "results"
    assert main(["fly", str(path), "--results", str(results), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0]
    assert not results.exists()
    assert main(["validate", str(path)]) == 2


def test_sensors_block_takes_yaml_lists_and_numbers(tmp_path):
    """Strict types do not refuse what YAML writes: a list for a vector, an integer for a float."""
    text = GOOD.replace("name: t1", "name: t1\nsensors: {imu_rate_hz: 400, installation: {imu_lever_arm_m: [1, 0, 0]}}")
    scenario, _ = load_scenario(_write(tmp_path, text))
    assert scenario.sensors["imu_rate_hz"] == 400


def test_yaml12_numbers_and_quoted_dates_are_read(tmp_path):
    """``6e2`` is a number in YAML 1.2 (PyYAML's YAML 1.1 reads it as text): a number field takes it, in the
    segments, the sensors and ahrs blocks, the gates and an integer field; a text field keeps the text.  A
    quoted date, as sense writes one, is the date."""
    text = (GOOD.replace("name: t1", "name: 6e2\nsensors: {imu_rate_hz: 4e2}\nahrs: {lever_arm_m: [7.1, 0, 3e-1]}")
            .replace("duration_s: 10}", "duration_s: 6e2}").replace("date: 2026-06-15", "date: '2026-06-15'")
            + "gates: {roll_rms_p95_deg: 6e-2, nees_mean_p50: {min: 2.5, max: 3.5e0}}\nmonte_carlo: {seeds: 1e1}\n")
    scenario, _ = load_scenario(_write(tmp_path, text))
    assert scenario.name == "6e2" and scenario.segments[0].duration_s == 600.0
    assert scenario.start.date.isoformat() == "2026-06-15" and scenario.monte_carlo.seeds == 10
    assert scenario.gates == {"roll_rms_p95_deg": 0.06, "nees_mean_p50": {"min": 2.5, "max": 3.5}}
    from runner.pipeline import ahrs_settings, sensor_spec

    spec = sensor_spec(scenario, _)
    assert spec.imu_rate_hz == 400.0
    assert ahrs_settings(spec, None, scenario.ahrs).lever_arm_m[2] == pytest.approx(0.3)


def test_validate_takes_the_gate_forms_run_evaluates(tmp_path, capsys):
    """Each form evaluate_gates takes validates: a bare limit in the metric's direction, {min: x}, {max: x}."""
    text = GOOD + ("gates: {nees_frac_inside_min: 0.9, nees_frac_inside_p50: {min: 0.9}, roll_rms_p95_deg: {max: 0.2},"
                   " nees_mean_p50: {min: 2, max: 4}, roll_mean_p95_deg: {min: -0.1, max: 0.1}}\n")
    path = _write(tmp_path, text)
    assert main(["validate", str(path)]) == 0, capsys.readouterr().err
    scenario, _ = load_scenario(path)
    from runner.scoring import evaluate_gates

    def verdict(values):  # one value per metric for every aggregate
        agg = {m: dict.fromkeys(("p50", "p95", "min", "max", "mean"), v) for m, v in values.items()}
        return {g.gate: g.passed for g in evaluate_gates(agg, scenario.gates)}

    good = verdict({"nees_frac_inside": 0.95, "roll_rms_deg": 0.1, "nees_mean": 3.0, "roll_mean_deg": 0.0})
    bad = verdict({"nees_frac_inside": 0.5, "roll_rms_deg": 0.3, "nees_mean": 4.5, "roll_mean_deg": -0.2})
    assert all(good.values()) and len(good) == 5 and not any(bad.values())


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "nope.yaml")


def test_unflyable_segment_names_file_and_segment(tmp_path, capsys):
    text = GOOD.replace("alt_m: 6000", "alt_m: 1100")
    text = text.replace("{type: cruise, duration_s: 10}", "{type: split_s, g: 4}")
    path = _write(tmp_path, text)
    results = tmp_path / "results"
    assert main(["fly", str(path), "--results", str(results), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert str(path) in err and "segment 0 (0:split_s)" in err and "floor" in err
    assert not results.exists() or not any(results.rglob("truth.parquet"))


# --- property-based: random documents never raise anything but ConfigError ---------------------
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=12), st.sampled_from(MANEUVERS + ["f16", "right", "2026-06-15"]))
keys = st.sampled_from(["name", "aircraft", "start", "segments", "type", "bank_deg", "g", "duration_s", "lat_deg",
                        "date", "rolls", "rate_deg_s", "direction", "sensors", "gates", "x"]) | st.text(max_size=6)
docs = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=6),
                    max_leaves=25)


def _valid_like():
    seg = st.fixed_dictionaries({"type": st.sampled_from(MANEUVERS)},
                                optional={"duration_s": scalars, "bank_deg": scalars, "g": scalars, "rolls": scalars})
    return st.fixed_dictionaries({
        "name": st.sampled_from(["a", "../x", "ok_1"]), "aircraft": st.sampled_from(["f16", "x"]),
        "start": st.dictionaries(st.sampled_from(["lat_deg", "lon_deg", "alt_m", "tas_mps", "heading_deg", "date"]),
                                 scalars, max_size=6),
        "segments": st.lists(seg, max_size=3),
    })


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=st.one_of(docs, _valid_like()))
def test_validator_raises_only_its_own_error(tmp_path, doc):
    path = tmp_path / "h.yaml"
    try:
        path.write_text(yaml.safe_dump(doc))
    except yaml.YAMLError:
        return
    try:
        load_scenario(path)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_random_text_raises_only_its_own_error(tmp_path, text):
    path = tmp_path / "t.yaml"
    path.write_text(text)
    try:
        load_scenario(path)
    except ConfigError as exc:
        assert "\n" not in str(exc)


def test_swing_key_names_a_scenario_or_none(tmp_path):
    (tmp_path / "my_swing.yaml").write_text((SCENARIOS / "swing.yaml").read_text())
    for value in ("my_swing.yaml", "none"):
        scenario, _ = load_scenario(_write(tmp_path, GOOD + f"swing: {value}\n", f"s_{value}.yaml"))
        assert scenario.swing == value
    with pytest.raises(ConfigError, match=r":9: swing: .*str"):
        load_scenario(_write(tmp_path, GOOD + "swing: 3\n", "bad_swing.yaml"))


def test_swing_and_gates_that_run_takes_validate(tmp_path, capsys):
    """The swing's gates with the default swing, a swing found in scenarios/, the largest seeds: all ok."""
    text = GOOD + ("gates: {swing_max_relative_max_deg: 1.0, roll_rms_p95_deg: 0.5}\n"
                   "monte_carlo: {seeds: 2, first_seed: 9223372036854775806}\n")
    for swing in ("", "swing: swing.yaml\n"):
        path = _write(tmp_path, text + swing)
        assert main(["validate", str(path)]) == 0, capsys.readouterr().err
    assert "ok" in capsys.readouterr().out


def test_a_broken_swing_file_is_named_with_the_key(tmp_path):
    (tmp_path / "sw.yaml").write_text((SCENARIOS / "swing.yaml").read_text().replace("turns: 1", "turns: 9", 1))
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path, GOOD + "swing: sw.yaml\n"), check_swing=True)
    msg = str(info.value)
    assert re.match(rf"{re.escape(str(tmp_path / 's.yaml'))}:9: swing: sw.yaml: {re.escape(str(tmp_path))}/sw.yaml:"
                    r"\d+: segments\[0\]\.turns: 9", msg), msg
    assert "\n" not in msg


def test_a_run_directorys_scenario_finds_its_swing_beside_it(tmp_path):
    """results/<scenario>/<stamp>/scenario.yaml names the swing where it was; the run put a copy beside it."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.yaml").write_text(GOOD + "swing: my_swing.yaml\n")
    with pytest.raises(ConfigError, match="swing: my_swing.yaml: no such scenario file"):
        load_scenario(run / "scenario.yaml", check_swing=True)
    (run / "swing.yaml").write_text((SCENARIOS / "swing.yaml").read_text())
    scenario, _ = load_scenario(run / "scenario.yaml", check_swing=True)
    assert scenario.swing == "my_swing.yaml"
    assert swing_file("my_swing.yaml", run / "scenario.yaml") == run / "swing.yaml"  # as run resolves it


def test_the_swing_choice_is_checked_only_where_the_scenario_makes_it(tmp_path, capsys, monkeypatch):
    """fly and sense fly no swing, and run --swing chooses its own: a scenario's missing swing file or its
    swing: none with a swing gate is for validate and a plain run to refuse, not for them."""
    import runner.flight

    def flew(*a, **k):
        raise RuntimeError("flew")  # the input checks passed

    monkeypatch.setattr(runner.flight, "fly", flew)
    missing = _write(tmp_path, GOOD + "swing: missing_swing.yaml\n", "missing.yaml")
    nosw = _write(tmp_path, GOOD + "swing: none\ngates: {swing_max_relative_max_deg: 1.0}\n", "nosw.yaml")
    load_scenario(missing)
    load_scenario(nosw)
    for path in (missing, nosw):
        assert main(["validate", str(path)]) == 2
    capsys.readouterr()
    res = str(tmp_path / "r")
    for argv in (["fly", str(missing)], ["run", str(missing), "--swing", "none"],
                 ["run", str(nosw), "--swing", str(SCENARIOS / "swing.yaml")]):
        with pytest.raises(RuntimeError, match="flew"):
            main([*argv, "--results", res, "--quiet"])
    assert main(["run", str(nosw), "--results", res, "--quiet"]) == 2
    assert "unknown gate 'swing_max_relative_max_deg'" in capsys.readouterr().err
