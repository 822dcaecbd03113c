"""The waypoint guide as an FMI 3.0 co-simulation FMU (issue 27 item 1): its waypoints as one
Float64 array parameter (waypoint_table, 32 x 3) beside the String, driving the same commands as
the FMI 2.0 guide given the same waypoints as a String; an invalid table refused at the call
(fmi3Error through the guard) with nothing changed. Each FMU run is in a child process (a host
crash is an exit status, not a lost test run)."""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu3", reason="pythonfmu3 is not installed (pip install 'wcr[fmi3]')")

import fmpy  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from wcr.fmi import build  # noqa: E402
from wcr.fmi.fmi3_guide import ROWS, TABLE, TABLE_SHAPE  # noqa: E402
from wcr.fmi.variables import GUIDE_VARIABLES  # noqa: E402

TESTS = Path(__file__).resolve().parent
#: The mission: a climb, a sideways leg with a hold, a return (m, m, s).
POINTS = [(0.6, 0.0, 0.0), (0.6, -0.4, 2.0), (0.2, -0.4, 0.5)]
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


@pytest.fixture(scope="module")
def guide3():
    return build.ensure_fmi3(build.BUILD_DIR, build.FMI3_GUIDE)


@pytest.fixture(scope="module")
def guide2():
    spec = next(s for s in build.FMUS if s.model_name == "WaypointGuide")
    fmu = build.BUILD_DIR / f"{spec.model_name}.fmu"
    return fmu if build.is_current(fmu) else build.build(spec, build.BUILD_DIR)


def run_child(code, *args, timeout=120):
    done = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=TESTS.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


# A closed loop of the guide with a kinematic robot (it drives at v_cmd along psi_cmd, psi
# following psi_cmd with a 0.5 s lag): the FMI 2.0 guide with the waypoints as the String, the
# FMI 3.0 guide with them as waypoint_table; every output of every step recorded.
LOOP = r"""
import json, math, sys
import fmpy
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
fmu2, fmu3, points = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
rows_used = len(points) if len(sys.argv) < 5 else int(sys.argv[4])   # 0: the String (default) wins
OUT = ("v_cmd", "psi_cmd", "manoeuvre")
FLAGS = ("holding", "done", "stalled")

def open_(path, cls):
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = cls(guid=md.guid if cls is FMU2Slave else md.instantiationToken, unzipDirectory=fmpy.extract(path),
            modelIdentifier=md.coSimulation.modelIdentifier, instanceName="guide")
    s.instantiate()
    return s, vr

def loop(s, vr, fmi3, h=0.05, n=600):
    X, Y, psi = 0.0, 0.0, 0.0
    rows = []
    get = s.getFloat64 if fmi3 else s.getReal
    setf = s.setFloat64 if fmi3 else s.setReal
    for k in range(n):
        v, pc, m = get([vr[o] for o in OUT])
        w = s.getInt32([vr["waypoint"]])[0] if fmi3 else s.getInteger([vr["waypoint"]])[0]
        flags = list(s.getBoolean([vr[f] for f in FLAGS]))
        rows.append([v, pc, m, w, *map(bool, flags)])
        psi_new = psi + (pc - psi) * (1 - math.exp(-h / 0.5))
        X += v * math.cos(psi) * h
        Y += v * math.sin(psi) * h
        psi = psi_new
        setf([vr["X"], vr["Y"], vr["psi"], vr["v_x"], vr["v_y"]], [X, Y, psi, v, 0.0])
        s.doStep(k * h, h)
    return rows

text = "; ".join(f"{x!r},{y!r},{t!r}" for x, y, t in points)
s2, vr2 = open_(fmu2, FMU2Slave)
s2.setupExperiment(startTime=0.0)
s2.enterInitializationMode()
if rows_used:
    s2.setString([vr2["waypoints"]], [text])
s2.exitInitializationMode()
rows2 = loop(s2, vr2, False)
s2.terminate(); s2.freeInstance()

s3, vr3 = open_(fmu3, FMU3Slave)
s3.enterInitializationMode()
flat = [float(x) for p in points for x in p] + [0.0] * (96 - 3 * len(points))
s3.setFloat64([vr3["waypoint_table"]], flat)
s3.setInt32([vr3["waypoint_rows"]], [rows_used])
table = list(s3.getFloat64([vr3["waypoint_table"]], nValues=96))
s3.exitInitializationMode()
rows3 = loop(s3, vr3, True)
s3.terminate(); s3.freeInstance()
print(json.dumps({"fmi2": rows2, "fmi3": rows3, "table": table}))
"""


def test_fmi3_guide_passes_validation_with_the_tables_variables_and_one_float64_array(guide3):
    assert validate_fmu(str(guide3)) == []
    md = fmpy.read_model_description(str(guide3))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
    by_name = {v.name: v for v in md.modelVariables}
    kinds = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
    for row in GUIDE_VARIABLES:                        # the same table as the FMI 2.0 guide
        v = by_name[row.name]
        assert v.type == kinds[row.type] and v.causality == row.causality and v.description == row.description
    table = by_name[TABLE]
    assert table.type == "Float64" and table.causality == "parameter" and table.variability == "fixed"
    assert [int(d.start) for d in table.dimensions] == list(TABLE_SHAPE)
    assert [v.name for v in md.modelVariables if v.dimensions] == [TABLE]      # the one array
    assert by_name[ROWS].type == "Int32" and by_name[ROWS].start == "0"       # the String by default
    assert build.is_current_fmi3(guide3) and guide3.name == "WaypointGuide-fmi3.fmu"
    with zipfile.ZipFile(guide3) as z:                  # the guard in front of pythonfmu3's binary
        assert "binaries/x86_64-linux/WaypointGuide_pythonfmu.so" in z.namelist()


def test_the_fmi3_guide_carries_neither_the_robots_model_nor_its_solver(guide3):
    # it shared the robot's FMI 3.0 adapter module, which imports the Integrator: the guide's FMU
    # carried the solver and its compiled model (0.5 MB, a 35 s compile at its build); now the
    # adapter lives in fmi3_adapter.py, which imports neither
    with zipfile.ZipFile(guide3) as z:
        names = z.namelist()
    code = [n.split("/", 2)[2] for n in names if n.startswith("resources/wcr_") and n.count("/") >= 2]
    assert "fmi/fmi3_guide.py" in code and "fmi/fmi3_adapter.py" in code
    assert not [n for n in code if n.startswith("solver/") and n not in ("solver/__init__.py", "solver/state_fields.py")]
    assert "physics/modal.py" not in code and "fmi/fmi3_slave.py" not in code


def test_waypoint_table_drives_the_same_commands_as_the_fmi2_guides_string(guide2, guide3):
    r = run_child(LOOP, guide2, guide3, json.dumps(POINTS))
    rows2, rows3 = r["fmi2"], r["fmi3"]
    assert len(rows2) == len(rows3) == 600
    assert r["table"][:9] == [x for p in POINTS for x in p]     # read back as set
    worst = max(abs(a - b) for r2, r3 in zip(rows2, rows3) for a, b in zip(r2[:3], r3[:3]))
    assert worst <= 1e-12                               # the same guide code on the same values
    assert [r[3:] for r in rows2] == [r[3:] for r in rows3]   # waypoint, holding, done, stalled
    # the mission is driven, not stuck at the start: the first waypoint is reached (the toy
    # robot here is no test of the guide's laws: test_guidance.py is)
    assert {1, 2} <= {r[3] for r in rows3}
    assert max(abs(r[0]) for r in rows3) > 0.01


def test_with_waypoint_rows_0_the_string_wins_over_a_set_table(guide2, guide3):
    # the table is set but waypoint_rows stays 0: both guides drive the String's default mission
    r = run_child(LOOP, guide2, guide3, json.dumps(POINTS), 0)
    assert r["fmi2"] == r["fmi3"]
    default = [float(x) for p in next(v for v in GUIDE_VARIABLES if v.name == "waypoints").start.split(";")
               for x in p.split(",")]
    assert default[:9] != [x for p in POINTS for x in p]   # another mission than the table's
    assert {1, 2} <= {row[3] for row in r["fmi3"]}


REFUSALS = r"""
import json, math, sys
import fmpy
from fmpy.fmi3 import FMU3Slave, fmi3Error
fmu3 = sys.argv[1]
md = fmpy.read_model_description(fmu3)
vr = {v.name: v.valueReference for v in md.modelVariables}
log = []
s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=fmpy.extract(fmu3), modelIdentifier="WaypointGuide",
              instanceName="guide")
s.instantiate(loggingOn=True, logMessage=lambda *a: log.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
lib = s.dll
import ctypes
def set_table(values):
    vrs = (ctypes.c_uint32 * 1)(vr["waypoint_table"])
    vals = (ctypes.c_double * len(values))(*values)
    return lib.fmi3SetFloat64(s.component, vrs, ctypes.c_size_t(1), vals, ctypes.c_size_t(len(values)))
def set_rows(n):
    vrs = (ctypes.c_uint32 * 1)(vr["waypoint_rows"])
    vals = (ctypes.c_int32 * 1)(n)
    return lib.fmi3SetInt32(s.component, vrs, ctypes.c_size_t(1), vals, ctypes.c_size_t(1))
def get_table():
    vrs = (ctypes.c_uint32 * 1)(vr["waypoint_table"])
    vals = (ctypes.c_double * 96)()
    status = lib.fmi3GetFloat64(s.component, vrs, ctypes.c_size_t(1), vals, ctypes.c_size_t(96))
    return status, list(vals)
def get_rows():
    vrs = (ctypes.c_uint32 * 1)(vr["waypoint_rows"])
    vals = (ctypes.c_int32 * 1)()
    lib.fmi3GetInt32(s.component, vrs, ctypes.c_size_t(1), vals, ctypes.c_size_t(1))
    return vals[0]
lib.fmi3SetFloat64.restype = lib.fmi3SetInt32.restype = lib.fmi3GetFloat64.restype = ctypes.c_int
lib.fmi3GetInt32.restype = ctypes.c_int
good = [0.5, 0.0, 0.0, 0.5, -0.3, 1.0] + [0.0] * 90
out = {"good": set_table(good), "rows_good": set_rows(2)}
out["after_good"] = get_table()[1][:6]
nan = list(good); nan[4] = math.nan
hold = list(good); hold[5] = -1.0
far = list(good); far[93] = 1e9          # an unused row: the whole table is checked
out["nan"] = set_table(nan)
out["hold"] = set_table(hold)
out["far"] = set_table(far)
out["short"] = set_table(good[:93])      # 31 rows
out["long"] = set_table(good + [0.0, 0.0, 0.0])   # 33 rows
out["rows_33"] = set_rows(33)
out["rows_negative"] = set_rows(-1)
status, after = get_table()
out["get"] = status
out["unchanged"] = after == good
out["rows_after"] = get_rows()
out["log"] = log
print(json.dumps(out))
"""


def test_an_invalid_waypoint_table_is_refused_at_the_call_and_changes_nothing(guide3):
    r = run_child(REFUSALS, guide3)
    assert r["good"] == OK and r["rows_good"] == OK and r["after_good"] == [0.5, 0.0, 0.0, 0.5, -0.3, 1.0]
    refused = ("nan", "hold", "far", "short", "long", "rows_33", "rows_negative")
    assert {k: r[k] for k in refused} == {k: ERROR for k in refused}
    assert r["get"] == OK and r["unchanged"] and r["rows_after"] == 2
    log = "\n".join(r["log"])
    assert "waypoint_table[2, 2] = nan m" in log and "waypoint_table[2, 3] = -1.0 s" in log
    assert "waypoint_table[32, 1] = 1000000000.0 m" in log
    assert "93 values for 1 value references" in log and "99 values for 1 value references" in log
    assert "waypoint_rows = 33" in log


GENERATED = r"""
import ctypes, json, sys
import fmpy
from fmpy.fmi3 import FMU3Slave
fmu3, tables = sys.argv[1], json.loads(sys.stdin.read())
md = fmpy.read_model_description(fmu3)
vr = {v.name: v.valueReference for v in md.modelVariables}["waypoint_table"]
s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=fmpy.extract(fmu3), modelIdentifier="WaypointGuide",
              instanceName="guide")
s.instantiate()
lib = s.dll
lib.fmi3SetFloat64.restype = lib.fmi3GetFloat64.restype = ctypes.c_int
vrs = (ctypes.c_uint32 * 1)(vr)
out = []
for values in tables:
    values = [float(v) for v in values]
    status = lib.fmi3SetFloat64(s.component, vrs, ctypes.c_size_t(1), (ctypes.c_double * 96)(*values),
                                ctypes.c_size_t(96))
    got = (ctypes.c_double * 96)()
    lib.fmi3GetFloat64(s.component, vrs, ctypes.c_size_t(1), got, ctypes.c_size_t(96))
    out.append([status, list(got)])
print(json.dumps(out))
"""


def generated_tables(seed=27, count=60):
    """Tables drawn at random: valid ones (X, Y within +-2 m, hold 0..10 s) and ones with one
    element made invalid (NaN, an infinity, a negative hold, a position beyond the wall's range)."""
    import math
    import random
    rng = random.Random(seed)
    tables = []
    for i in range(count):
        t = [v for _ in range(TABLE_SHAPE[0]) for v in (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0, 10))]
        if i % 2:
            k = rng.randrange(len(t))
            t[k] = rng.choice([math.nan, math.inf, -math.inf, -rng.uniform(1e-9, 5) if k % 3 == 2 else 2e6])
        tables.append(t)
    return tables


def test_generated_tables_are_taken_exactly_when_valid_and_a_refusal_keeps_the_last_one(guide3):
    from wcr.fmi.fmi3_guide import table_refusal
    tables = generated_tables()
    done = subprocess.run([sys.executable, "-c", GENERATED, str(guide3)], input=json.dumps(tables, allow_nan=True),
                          capture_output=True, text=True, timeout=120, cwd=TESTS.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(done.stdout.strip().splitlines()[-1])
    kept = [0.0] * 96                                   # the table's start values
    refused = 0
    for table, (status, got) in zip(tables, results):
        if table_refusal(table) is None:
            assert status == OK and got == table        # taken bit for bit
            kept = table
        else:
            refused += 1
            assert status == ERROR and got == kept      # refused: the last valid table stays
    assert refused == 30 and len(results) == 60
