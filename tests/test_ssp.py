"""SSP systems the project did not write, through the co-simulation master: opened safely, their
meaning (units, types, transformations, initial exchange) applied as SSP 1.0 says and as libcosim
computes it, and every refusal one line naming what is wrong.

The FMU is the test suite's own (tests/probe_fmu.c, compiled here), the SSDs are written as text."""
import hashlib
import math
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

import probe_fmu as P
from probe_fmu import probes  # noqa: F401  (the fixture)
from wcr.cosim import master, mission, ssp_read
from wcr.cosim.errors import CosimError

ROOT = Path(__file__).resolve().parent.parent
RECORD = ["A.y", "A.x", "A.n", "A.b", "B.u", "B.y", "B.x", "B.n", "B.b", "C.u", "C.y", "C.x", "C.n", "C.b"]
KIND = {"u": "real", "y": "real", "x": "real", "n": "integer", "b": "boolean"}


def libcosim(ssp, steps, step):
    """Every RECORD signal after each of ``steps`` steps of OSP libcosim's fixed-step master."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    index = {n: ex.slave_index_from_instance_name(n) for n in "ABC"}
    refs = {n: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for n, i in index.items()}
    rows = []
    for k in range(1, steps + 1):
        assert ex.simulate_until(int(round(k * step * 1e9)))
        row = []
        for s in RECORD:
            c, v = s.split(".")
            read = getattr(observer, f"last_{KIND[v]}_values")
            row.append(float(read(index[c], [refs[c][v]])[0]))
        rows.append(row)
    return np.array(rows)


def ours(ssp, steps, step, algorithm="jacobi"):
    r = master.simulate(ssp, steps * step, step, algorithm, RECORD)
    return np.array([[r[s][k] for s in RECORD] for k in range(1, steps + 1)]), r


def test_a_linear_transformation_and_the_initial_exchange_give_libcosims_values(probes, tmp_path):
    # A.y -> B.u through target = 0.5 source + 0.125; A.u fed back from B's state; B and C see
    # their inputs' direct feedthrough already in initialisation. Hand-derived start: A.u = B.x
    # = c_B = 0.25, A.y = 0.75 + 2 * 0.25 = 1.25, B.u = 0.5 * 1.25 + 0.125 = 0.75, B.y = 0.25 -
    # 1.5 * 0.75 = -0.875, C.u = B.y; A.n = k = 3 reaches B.i_in and C.i_in before the first step.
    ssp = P.chain(tmp_path, probes, transformation='<ssc:LinearTransformation factor="0.5" offset="0.125"/>')
    mine, r = ours(ssp, 30, 0.01)
    assert (r["B.u"][0], r["B.y"][0], r["C.u"][0], r["C.n"][0]) == (0.75, -0.875, -0.875, 3.0)
    assert np.abs(mine - libcosim(ssp, 30, 0.01)).max() <= 1e-9      # measured 1.4e-17


@pytest.mark.parametrize("units, factor, offset", [(("ProbeMm", "ProbeM"), "0.001", "0"),
                                                   (("ProbeDegC", "ProbeK"), "1", "273.15")])
def test_a_unit_conversion_gives_what_libcosim_gives_with_the_conversion_written_out(probes, tmp_path, units, factor,
                                                                                      offset):
    # libcosim converts no units: the same system with the conversion as a LinearTransformation
    # is what it computes; the master converts A.y (mm, degC) into B.u (m, K) by itself.
    a, b = units
    converted = P.chain(tmp_path, probes, a=a, b=b, c=b)
    (tmp_path / "explicit").mkdir()
    explicit = P.chain(tmp_path / "explicit", probes, a=a, b=b, c=b, extra_ab=' suppressUnitConversion="true"',
                       transformation=f'<ssc:LinearTransformation factor="{factor}" offset="{offset}"/>')
    mine, r = ours(converted, 20, 0.01)
    assert r["B.u"][0] == pytest.approx(float(factor) * r["A.y"][0] + float(offset), rel=1e-15)
    assert np.abs(mine - libcosim(explicit, 20, 0.01)).max() <= 1e-9
    assert np.abs(mine - ours(explicit, 20, 0.01)[0]).max() <= 1e-9
    # suppressUnitConversion is an xs:boolean: "1" is true as "true" is (red team 13: "1" was
    # taken for false and the connection refused as a unit mismatch)
    (tmp_path / "one").mkdir()
    one = P.chain(tmp_path / "one", probes, a=a, b=b, c=b, extra_ab=' suppressUnitConversion="1"',
                  transformation=f'<ssc:LinearTransformation factor="{factor}" offset="{offset}"/>')
    assert np.array_equal(ours(one, 20, 0.01)[0], ours(explicit, 20, 0.01)[0])


def _refusal(tmp_path, probes, text):
    ssp = P.write(tmp_path / "refused.ssp", text, {f"resources/{n}.fmu": probes[n] for n in P.VARIANTS})
    with pytest.raises(CosimError) as info:
        master.simulate(ssp, 0.05, 0.01)
    message = str(info.value)
    assert "\n" not in message
    return message


def _two(a="ProbeN", b="ProbeN", conns=None, params_b=""):
    comps = [("A", f"resources/{a}.fmu", P.probe_connectors(*P.VARIANTS[a]), ""),
             ("B", f"resources/{b}.fmu", P.probe_connectors(*P.VARIANTS[b]), params_b)]
    return P.ssd(comps, "\n".join(conns or [P.connection("A", "y", "B", "u")]))


def test_boolean_and_integer_mappings_are_applied_and_an_unmapped_value_is_refused(probes, tmp_path):
    # A.b = (u > 0.5) xor b_in = false at A.u = 0, mapped to true; A.n = k + steps: 3 at the
    # start, mapped to 30; after one step A.n = 4, which the map does not hold.
    boolean = ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
               '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>')
    integer = '<ssc:IntegerMappingTransformation><ssc:MapEntry source="3" target="30"/></ssc:IntegerMappingTransformation>'
    text = _two(conns=[P.connection("A", "b", "B", "b_in", boolean), P.connection("A", "n", "B", "i_in", integer)])
    text = text.replace('<ssd:Connectors>', '<ssd:Connectors>', 1)
    ssp = P.write(tmp_path / "maps.ssp", text.replace(
        '</ssd:Connectors></ssd:Component>', '</ssd:Connectors>' + P.inline_parameters({"k": ("Integer", "3")})
        + '</ssd:Component>', 1), {"resources/ProbeN.fmu": probes["ProbeN"]})
    r = master.simulate(ssp, 0.01, 0.01, record=["A.b", "A.n", "B.b_in", "B.i_in"])
    assert (r["A.b"][0], r["B.b_in"][0], r["A.n"][0], r["B.i_in"][0]) == (0.0, 1.0, 3.0, 30.0)
    with pytest.raises(CosimError, match=r"connection A\.n -> B\.i_in at t = 0\.01 s: the value 4 has no entry"):
        master.simulate(ssp, 0.05, 0.01)


def test_a_unit_only_the_ssd_defines_is_converted_by_that_definition(probes, tmp_path):
    # lbf has no definition in its FMU: refused as it stands, converted (1 lbf = 4.4482216152605 N)
    # once the SSD's ssd:Units defines it.
    assert "unit 'lbf' has no definition" in _refusal(tmp_path, probes, _two("ProbeLbf", "ProbeN"))
    units = ('<ssd:Units><ssc:Unit name="lbf"><ssc:BaseUnit kg="1" m="1" s="-2" factor="4.4482216152605"/>'
             '</ssc:Unit></ssd:Units>')
    comps = [("A", "resources/ProbeLbf.fmu", P.probe_connectors("lbf", "lbf"), P.inline_parameters({"c": ("Real", "2")})),
             ("B", "resources/ProbeN.fmu", P.probe_connectors("N", "N"), "")]
    ssp = P.write(tmp_path / "lbf.ssp", P.ssd(comps, P.connection("A", "y", "B", "u"), units=units),
                  {"resources/ProbeLbf.fmu": probes["ProbeLbf"], "resources/ProbeN.fmu": probes["ProbeN"]})
    r = master.simulate(ssp, 0.01, 0.01, record=["A.y", "B.u"])
    assert r["A.y"][0] == 2.0 and r["B.u"][0] == 2.0 * 4.4482216152605


def test_units_that_cannot_be_converted_are_refused_naming_the_connection(probes, tmp_path):
    assert _refusal(tmp_path, probes, _two("ProbeNm", "ProbeN")).startswith(
        "connection A.y -> B.u: N.m into N: the units have different base units")


def test_a_type_change_without_a_transformation_is_refused(probes, tmp_path):
    message = _refusal(tmp_path, probes, _two(conns=[P.connection("A", "y", "B", "i_in")]))
    assert message.startswith("connection A.y -> B.i_in: Real into Integer")
    message = _refusal(tmp_path, probes, _two(conns=[P.connection("A", "n", "B", "b_in")]))
    assert message.startswith("connection A.n -> B.b_in: Integer into Boolean")


def test_two_connections_into_one_input_are_refused_naming_the_input(probes, tmp_path):
    message = _refusal(tmp_path, probes, _two(conns=[P.connection("A", "y", "B", "u"), P.connection("A", "x", "B", "u")]))
    assert message.startswith("input B.u has two connections (A.y -> B.u and A.x -> B.u)")


@pytest.mark.parametrize("binding, expected", [
    ({"c": ("String", "fast")}, "parameter binding B.c (component 'B''s inline parameter set): a String value ('fast') "
                                "for the Real parameter c"),
    ({"y": ("Real", "1.0")}, "y is of causality output, not a parameter or input"),
    ({"cc": ("Real", "1.0")}, "component 'B' has no variable 'cc'"),
    ({"k": ("Integer", "2.5")}, "'2.5' is not an integer"),
    ({"b_in": ("Boolean", "maybe")}, "'maybe' is not a Boolean"),
])
def test_a_binding_that_does_not_fit_its_variable_is_refused_naming_it(probes, tmp_path, binding, expected):
    assert expected in _refusal(tmp_path, probes, _two(params_b=P.inline_parameters(binding)))


def test_the_callers_parameters_take_precedence_and_are_checked_like_bindings(probes, tmp_path):
    ssp = P.chain(tmp_path, probes)
    before = hashlib.sha256(ssp.read_bytes()).hexdigest()
    r = master.simulate(ssp, 0.02, 0.01, record=["A.x", "A.n"], parameters={"A.c": "2.5", "A.k": 7})
    assert r["A.x"][0] == 2.5 and r["A.n"][0] == 7.0            # the SSD binds c = 0.75, k = 3
    assert hashlib.sha256(ssp.read_bytes()).hexdigest() == before
    with pytest.raises(CosimError, match=r"^parameter A\.c: 'fast' is not a number"):
        master.simulate(ssp, 0.02, 0.01, parameters={"A.c": "fast"})


def test_a_source_outside_the_archive_is_refused_before_anything_is_loaded(probes, tmp_path):
    # A planted FMU beside the archive is never instantiated: the source must name a member.
    planted = P.copy(probes["ProbeN"], tmp_path / "ProbeN.fmu")
    text = _two().replace('source="resources/ProbeN.fmu"', 'source="resources/../../ProbeN.fmu"', 1)
    assert "leaves the archive ('..'): refused" in _refusal(tmp_path, probes, text)
    assert planted.exists()


def test_a_symbolic_link_member_is_refused(probes, tmp_path):
    path = tmp_path / "link.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", _two())
        z.write(probes["ProbeN"], "resources/real.fmu")
        link = zipfile.ZipInfo("resources/ProbeN.fmu")
        link.external_attr = (0o120777 << 16)
        z.writestr(link, "real.fmu")
    with pytest.raises(CosimError, match="member 'resources/ProbeN.fmu' is a symbolic link: refused"):
        master.load(path)


def test_an_fmu_that_inflates_beyond_the_ratio_cap_is_refused_and_nothing_unreferenced_is_read(probes, tmp_path):
    bomb = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(probes["ProbeN"]) as src, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        for n in src.namelist():
            z.writestr(n, src.read(n))
        z.writestr("resources/zeros.bin", bytes(4 * 2 ** 20))
    ssp = P.write(tmp_path / "bomb.ssp", _two(), {"resources/ProbeN.fmu": bomb})
    with pytest.raises(CosimError, match="'resources/zeros.bin' inflates more than 200 times"):
        master.simulate(ssp, 0.05, 0.01)
    # an unreferenced member of the same kind is never inflated, nor an FMU's sources
    ssp = P.write(tmp_path / "unused.ssp", _two(), {"resources/ProbeN.fmu": probes["ProbeN"]},
                  {"resources/unused.bin": bytes(4 * 2 ** 20)})
    assert len(master.simulate(ssp, 0.05, 0.01)) == 6
    with zipfile.ZipFile(probes["ProbeN"]) as src, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        for n in src.namelist():
            z.writestr(n, src.read(n))
        z.writestr("sources/zeros.c", bytes(4 * 2 ** 20))
    ssp = P.write(tmp_path / "sources.ssp", _two(), {"resources/ProbeN.fmu": bomb})
    assert len(master.simulate(ssp, 0.05, 0.01)) == 6


def test_the_total_size_cap_refuses_a_system_whose_files_exceed_it(probes, tmp_path, monkeypatch):
    from wcr.fmi import archive
    monkeypatch.setattr(archive, "MAX_TOTAL", 20_000)       # the caps' one source
    ssp = P.write(tmp_path / "big.ssp", _two(), {"resources/ProbeN.fmu": probes["ProbeN"]})
    with pytest.raises(CosimError, match="exceed 0 MiB unpacked: refused"):
        master.simulate(ssp, 0.05, 0.01)


def test_a_refused_input_names_the_connection_that_delivered_it(tmp_path):
    # The thrust reaches the robot through a transformation that makes it 0 N: the robot refuses
    # the value, and the message names the connection as well as the variable.
    src = zipfile.ZipFile(mission.write(tmp_path / "closed_loop.ssp"))
    path = tmp_path / "zero_thrust.ssp"
    old = b'startElement="adhesion" startConnector="F_a" endElement="robot" endConnector="F_a"/>'
    with zipfile.ZipFile(path, "w") as z:
        for n in src.namelist():
            data = src.read(n)
            if n == "SystemStructure.ssd":
                assert old in data
                data = data.replace(old, old[:-2] + b'><ssc:LinearTransformation factor="0"/></ssd:Connection>')
            z.writestr(n, data)
    with pytest.raises(CosimError) as info:
        master.simulate(path, 0.05, 0.01, record=["robot.X"])
    assert "robot refused F_a = 0 N from adhesion.F_a -> robot.F_a at t = 0 s" in str(info.value)


def test_the_array_master_gives_the_numbers_of_the_per_connection_loop_to_the_last_bit():
    # b6051d7's loop (tests/reference_master.py) against the array master, both missions, both
    # algorithms, 2 s at 10 ms (the full 90 s and 150 s runs were compared once: equal too).
    import reference_master
    for sweep in (False, True):
        ssp = mission.write(sweep=sweep)
        for algorithm in ("jacobi", "gauss-seidel"):
            new = master.simulate(ssp, 2.0, 0.01, algorithm, list(mission.RECORD))
            old = reference_master.simulate(ssp, 2.0, 0.01, algorithm, list(mission.RECORD))
            for name in old.dtype.names:
                assert np.array_equal(new[name], old[name]), (sweep, algorithm, name)


# --- the command line: a foreign system runs, a malformed one is one line -------------------

def wcr(*args):
    """`wcr cosim ARGS` in a child process; its first stderr line, which says which SSP runs
    (issue 25: "wcr cosim: running PATH"), is checked and taken off, so that stderr holds what
    the run itself said."""
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    first, _, rest = done.stderr.partition("\n")
    if first.startswith("wcr cosim: running "):
        done.stderr = rest
    return done


def test_wcr_cosim_records_every_input_and_output_of_a_foreign_system_as_libcosim_computes_them(probes, tmp_path):
    ssp = P.chain(tmp_path, probes, transformation='<ssc:LinearTransformation factor="0.5" offset="0.125"/>')
    done = wcr(ssp, "--stop-time", "0.1", "--output", tmp_path / "chain.csv")
    assert done.returncode == 0, done.stderr
    header = (tmp_path / "chain.csv").read_text().splitlines()[0].split(",")
    assert set(RECORD) | {"A.u", "A.i_in", "A.b_in"} <= set(header) and len(header) == 1 + 3 * 7
    table = np.loadtxt(tmp_path / "chain.csv", delimiter=",", skiprows=1)
    mine = table[1:, [header.index(s) for s in RECORD]]
    assert np.abs(mine - libcosim(ssp, 10, 0.01)).max() <= 1e-9
    done = wcr(ssp, "--stop-time", "0.1", "--master", "fmpy")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert done.stderr.strip() == ("error: --master fmpy: connection A.y -> B.u has a linear transformation, which "
                                   "fmpy's simulate_ssp ignores; the project's master (--master wcr) runs it")


def test_fmpy_runs_a_foreign_system_and_says_where_its_initial_exchange_differs(probes, tmp_path):
    # fmpy exchanges once after initialisation; B.u depends on A.y, which depends on A.u (fed by
    # B's state) during initialisation: its first step differs from the fixed point, and says so.
    outputs = "".join(P.connector(n, "output", t, u) for n, t, u in (("y", "Real", "N"), ("x", "Real", None),
                                                                     ("n", "Integer", None), ("b", "Boolean", None)))
    comps = [("A", "resources/ProbeN.fmu", P.connector("u", "input", "Real", "N") + outputs,
              P.inline_parameters({"c": ("Real", "0.75"), "gain": ("Real", "2.0")})),
             ("B", "resources/ProbeN.fmu", P.probe_connectors("N", "N"), P.inline_parameters({"c": ("Real", "0.25")}))]
    conns = [P.connection("A", "y", "B", "u"), P.connection("A", "n", "B", "i_in"), P.connection("A", "b", "B", "b_in"),
             P.connection("B", "x", "A", "u")]
    ssp = P.write(tmp_path / "two.ssp", P.ssd(comps, "\n".join(conns)), {"resources/ProbeN.fmu": probes["ProbeN"]})
    done = wcr(ssp, "--stop-time", "0.1", "--master", "fmpy", "--output", tmp_path / "fmpy.csv")
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().startswith("warning: fmpy's first step differs from SSP's initial exchange (B.y = 1 after "
                                          "it, 1.5 with the project's master)")
    assert len(done.stderr.strip().splitlines()) == 1


def test_fmpy_is_refused_what_its_runner_would_do_otherwise_than_ssp_means(probes, tmp_path):
    from wcr.cosim import fmpy_ssp
    # A.i_in and A.b_in have no connection: through stack_defects.fmpy_ssp_unconnected_inputs
    # they keep their start values, as in the project's master, so fmpy may run the chain
    plain = P.chain(tmp_path, probes)
    assert fmpy_ssp.cannot(master.load(plain)) is None
    signals = ["A.i_in", "A.b_in"]
    mine = master.simulate(plain, 0.1, 0.01, record=signals)
    theirs = fmpy_ssp.simulate(plain, 0.1, 0.01, record=signals)
    assert len(theirs) == 10
    for s in signals:   # the start values all along (fmpy's own pairing fed them another input's source)
        assert np.all(theirs[s] == mine[s][0]) and np.all(mine[s] == mine[s][0]), s
    (tmp_path / "units").mkdir()
    assert fmpy_ssp.cannot(master.load(P.chain(tmp_path / "units", probes, a="ProbeMm", b="ProbeM", c="ProbeM"))) == (
        "connection A.y -> B.u converts mm into m, which fmpy's simulate_ssp does not")


def test_wcr_cosim_ends_with_the_reason_when_a_component_reports_no_progress(probes, tmp_path):
    comps = [("A", "resources/ProbeStall.fmu", P.connector("u", "input", "Real"),
              P.inline_parameters({"threshold": ("Real", "-1")}))]
    ssp = P.write(tmp_path / "stall.ssp", P.ssd(comps, ""), {"resources/ProbeStall.fmu": probes["ProbeStall"]})
    done = wcr(ssp, "--stop-time", "1")
    assert done.returncode == 2
    assert done.stderr.strip().startswith("error: component 'A' reports no progress at t = 0.01 s")


def test_wcr_cosim_waypoints_need_a_component_that_has_them(probes, tmp_path):
    done = wcr(P.chain(tmp_path, probes), "--waypoints", "1,0,0", "--stop-time", "0.1")
    assert done.returncode == 2
    assert done.stderr.strip() == ("wcr cosim: error: --waypoints: no component of the system has a String parameter "
                                   "'waypoints' (set a guide's own parameters with --set COMPONENT.VARIABLE=VALUE)")


def test_wcr_cosim_refuses_a_stop_time_not_after_the_start(probes, tmp_path):
    done = wcr(P.chain(tmp_path, probes), "--stop-time", "-1")
    assert done.returncode == 2
    assert done.stderr.strip() == "wcr cosim: error: stop time -1 s: it must be finite and after the start time (0 s)"


def test_wcr_cosim_refuses_a_variable_given_twice_and_a_unit_typed_after_a_number_in_one_line(probes, tmp_path):
    # found by a user's trial (issue 23): the second value silently won, and '2kg' did not say
    # which unit the number is in
    mission_ssp = P.chain(tmp_path, probes)
    for args, line in (
            (["--set", "A.gain=2", "--set", "A.gain=3"],
             "wcr cosim: error: --set A.gain given twice, as '2' and '3': give it once"),
            (["--set", "A.gain=2 kg"],
             "error: parameter A.gain: '2 kg' is not a number (the parameter gain is Real)")):
        done = wcr(mission_ssp, *args, "--stop-time", "0.1")
        assert done.returncode == 2 and done.stderr.strip() == line, (args, done.stderr)
    ssp = mission.write()
    done = wcr(ssp, "--set", "robot.m=2kg", "--stop-time", "0.1")
    assert done.returncode == 2 and done.stderr.strip() == (
        "error: parameter robot.m: '2kg' is not a number (the parameter m is Real, in kg: give the number alone)")
    done = wcr(ssp, "--set", "guide.waypoints=1,0,0", "--waypoints", "2,0,0", "--stop-time", "0.1")
    assert done.returncode == 2 and done.stderr.strip() == (
        "wcr cosim: error: --waypoints and --set guide.waypoints both give guide's waypoints: give them once")


def test_wcr_cosim_takes_a_mission_whose_first_waypoint_lies_below_the_start():
    # argparse took "-0.3,0,2" for an option and refused: "argument --waypoints: expected one argument"
    out = []
    for how in (["--waypoints", "-0.3,0,2"], ["--waypoints=-0.3,0,2"]):
        done = wcr(*how, "--stop-time", "0.2", "--step", "0.1")
        assert done.returncode == 0, (how, done.stderr)
        out.append(done.stdout)
    assert out[0] == out[1]


def test_wcr_cosim_refuses_a_pull_the_starting_thrust_cannot_hold_and_says_when_the_robot_slides():
    # A 50 N pull down the wall on the paper robot: at F_a_max = 137.34 N the friction would hold
    # mu_r F_a_max = 68.67 N of m g + 50 N = 67.17 N (so held_against_external_force passes it: a
    # 60 N pull is refused there, tests/test_external_force.py), but the thrust starts at
    # F_a_start = 92.92 N, whose friction is 46.46 N: the robot slides before the thrust has risen,
    # and then has 1.5 N to stop with. The command refuses it before the run (red team 13), naming
    # the F_a_start that would hold it (67.17 / 0.5 = 134.34 N).
    done = wcr("--waypoints", "0.6,0,2", "--set", "robot.F_dX=-50", "--stop-time", "3", "--step", "0.05")
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        "wcr cosim: error: refused before the run: robot.F_dX = -50 N: with the weight m g = 17.17 N the wheels "
        "must hold 67.17 N along the wall from the first step, but the thrust starts at adhesion.F_a_start = "
        "92.92 N, whose friction is mu_r F_a_start = 46.46 N: the robot slides until the thrust has risen (set "
        "adhesion.F_a_start to at least 134.3 N)"), done.stderr
    # run anyway (the master has no such check): it slides at full friction, which the command's
    # warning says (before, a co-simulation said nothing of it until a controller's input range
    # refused the robot's speed): at most (9.81 + 50 / 1.75) m/s2 with no friction at all
    from wcr.cli import _not_held
    from wcr.cosim import mission
    ssp = mission.write()
    given = mission.follow_robot_in(ssp, {"guide.waypoints": "0.6,0,2", "robot.F_dX": "-50"})
    result = master.simulate(ssp, 3.0, 0.05, parameters=given)
    line = _not_held(result)
    assert line.startswith("the robot is not holding: from t = 0.1 s every wheel slides at full friction; "
                           "at t = 3 s it moves at "), line
    speed = float(line.split("moves at ")[1].split(" m/s")[0])
    assert "down the wall" in line and 0 < speed <= (9.81 + 50 / 1.75) * 3, line


def test_wcr_cosim_check_exits_non_zero_on_a_missed_mission():
    done = wcr("--stop-time", "1", "--waypoints", "0.5,0,0", "--set", "robot.m=2.0", "--check")
    assert done.returncode == 1, done.stderr
    assert "miss: the robot ends at" in done.stderr
    # and, as a hint, that the guide had not finished: a run too short is the likeliest cause
    assert done.stderr.strip().splitlines()[-1] == (
        "note: the run ended at t = 1 s, before guide.done reported the mission done: a longer --stop-time may "
        "be all it needs"), done.stderr


SOURCES = ["../ProbeN.fmu", "resources/../../ProbeN.fmu", "/tmp/ProbeN.fmu", "file:///tmp/ProbeN.fmu",
           "resources/%2e%2e/%2e%2e/ProbeN.fmu", "resources\\..\\ProbeN.fmu", "http://example.invalid/x.fmu", "",
           "resources/missing.fmu"]
BOMB = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;">'
        '<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>\n')
EXTERNAL = '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY ext SYSTEM "file:///etc/passwd">]>\n'


@st.composite
def malformed(draw):
    """(archive bytes' writer, what it breaks): SSDs and archives that no master should run."""
    text = _two(params_b=P.inline_parameters({"c": ("Real", "0.5")}))
    kind = draw(st.sampled_from(["source", "dtd", "truncated", "bytes", "connector", "binding", "units", "types",
                                 "twice", "member", "fmu", "md_dtd", "not_zip", "unsupported"]))
    members = {"resources/ProbeN.fmu": "ProbeN", "resources/ProbeNm.fmu": "ProbeNm"}
    extra = {}
    if kind == "source":
        text = text.replace('source="resources/ProbeN.fmu"', f'source="{draw(st.sampled_from(SOURCES))}"', 1)
    elif kind == "dtd":
        body = text.split("\n", 1)[1]
        text = draw(st.sampled_from([BOMB, EXTERNAL])) + body.replace('name="probes">', 'name="probes&lol3;">', 1) \
            if draw(st.booleans()) else EXTERNAL + body.replace('name="probes">', 'name="&ext;">', 1)
    elif kind == "truncated":
        text = text[:draw(st.integers(0, len(text) - 30))]
    elif kind == "bytes":
        text = draw(st.binary(max_size=200))
    elif kind == "connector":
        name = draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8).filter(
            lambda s: s not in ("u", "y", "x", "n", "b", "i_in", "b_in")))
        text = text.replace('endConnector="u"', f'endConnector="{name}"', 1)
    elif kind == "binding":
        name, vtype, value = draw(st.sampled_from([("c", "String", "x"), ("y", "Real", "1"), ("nope", "Real", "1"),
                                                   ("c", "Real", "abc"), ("k", "Integer", "1e3"),
                                                   ("c", "Boolean", "true"), ("c", "Real", "nan")]))
        text = text.replace('<ssv:Parameter name="c"><ssv:Real value="0.5"/>',
                            f'<ssv:Parameter name="{name}"><ssv:{vtype} value="{value}"/>', 1)
    elif kind == "units":
        text = text.replace('resources/ProbeN.fmu" type', 'resources/ProbeNm.fmu" type', 1).replace(
            'unit="N"/></ssd:Connector><ssd:Connector name="i_in"', 'unit="N.m"/></ssd:Connector><ssd:Connector name="i_in"', 1)
    elif kind == "types":
        text = text.replace('startConnector="y"', f'startConnector="{draw(st.sampled_from(["n", "b"]))}"', 1)
    elif kind == "unsupported":       # SSP 1.0 constructs the master refuses rather than ignores
        plain = text
        text = draw(st.sampled_from([
            text.replace("</ssd:Elements>", '<ssd:System name="inner"/></ssd:Elements>'),
            text.replace('<ssd:ParameterBinding>', '<ssd:ParameterBinding><ssd:ParameterMapping/>', 1),
            re.sub(r'(endConnector="u")(/>|>)', lambda m: m.group(1) + '><ssc:EnumerationMappingTransformation name="e">'
                   '<ssc:MapEntry source="a" target="b"/></ssc:EnumerationMappingTransformation>'
                   + ('</ssd:Connection>' if m.group(2) == "/>" else ""), text, count=1),
            text.replace('startElement="A"', '', 1),
            text.replace('type="application/x-fmu-sharedlibrary"', 'type="application/x-ssp-package"', 1)]))
        assume(text != plain)         # a construct that this system's text cannot take is no case
    elif kind == "twice":
        text = text.replace("</ssd:Connections>", P.connection("A", "x", "B", "u") + "</ssd:Connections>")
    elif kind == "member":
        extra[draw(st.sampled_from(["../evil.txt", "/abs.txt", "resources/../../x"]))] = b"x"
    elif kind == "fmu":
        members["resources/ProbeN.fmu"] = draw(st.sampled_from([b"", b"PK\x03\x04broken", b"not an fmu at all"]))
    elif kind == "md_dtd":
        members["resources/ProbeN.fmu"] = "md_dtd"
    return kind, text, members, extra, draw(st.sampled_from(["wcr", "fmpy"]))


@settings(max_examples=14, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(case=malformed())
def test_a_malformed_archive_or_system_ends_in_one_line_and_a_non_zero_exit(probes, tmp_path, case):
    kind, text, members, extra, which = case
    path = tmp_path / "malformed.ssp"
    if kind == "not_zip":
        path.write_bytes(text.encode() if isinstance(text, str) else text)
    else:
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("SystemStructure.ssd", text)
            for member, what in members.items():
                if isinstance(what, bytes):
                    z.writestr(member, what)
                elif what == "md_dtd":
                    with zipfile.ZipFile(probes["ProbeN"]) as src:
                        inner = tmp_path / "md_dtd.fmu"
                        with zipfile.ZipFile(inner, "w") as out:
                            for n in src.namelist():
                                data = src.read(n)
                                if n == "modelDescription.xml":
                                    data = BOMB.encode() + data.split(b"\n", 1)[1]
                                out.writestr(n, data)
                    z.write(inner, member)
                else:
                    z.write(probes[what], member)
            for member, data in extra.items():
                z.writestr(zipfile.ZipInfo(member), data)
    done = wcr(path, "--stop-time", "0.05", "--master", which)
    lines = done.stderr.strip().splitlines()
    assert done.returncode != 0, (kind, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr and 1 <= len(lines) <= 3, (kind, done.stderr)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_a_get_refused_mid_run_ends_it_naming_the_component_and_keeps_the_finished_rows(probes, tmp_path, algorithm):
    # A refuses every get once it has taken 3 steps (k = -1003): the values after the third step
    # at t = 0.03 s cannot be read, so the run ends there in one message naming A and the time,
    # with the rows of t = 0, 0.01 and 0.02 s
    ssp = P.chain(tmp_path, probes, params_a={"c": ("Real", "0.75"), "gain": ("Real", "2.0"), "k": ("Integer", "-1003")})
    with pytest.raises(master.CosimError, match=r"^component 'A' refused to give its values at t = 0\.03 s") as err:
        master.simulate(ssp, 1.0, 0.01, algorithm, RECORD)
    assert err.value.result is not None and list(err.value.result["time"]) == pytest.approx([0.0, 0.01, 0.02], abs=1e-12)


def test_waypoints_given_over_the_missions_arrays_are_the_ones_driven_and_judged(tmp_path):
    # The shipped mission binds its waypoints twice, as the String and as the Real arrays
    # (wp_count >= 1 selects the arrays, for OMSimulator): a String given over it must replace
    # both, or the robot silently drives the SSP's mission (it did: --waypoints was ignored).
    # One waypoint 0.3 m up from the start, 20 s at 50 ms: the SSP's own first waypoint is 1 m
    # up, so driving that instead passes 0.3 m and does not stop there.
    from wcr.cosim import mission
    ssp = mission.write()
    for given in ({"guide.waypoints": "0.3,0,0"}, {"guide.waypoints": "0.3,0,0", "guide.wp_count": "0"}):
        r = master.simulate(ssp, 20.0, 0.05, record=["robot.X", "robot.Y"], parameters=given)
        assert math.hypot(r["robot.X"][-1] - 0.3, r["robot.Y"][-1]) <= 0.005, (given, r["robot.X"][-1])
        assert mission.mission_of(ssp, given)["waypoints"] == [(0.3, 0.0, 0.0)]
    # the arrays given explicitly still win (the one rule): wp_count = 1 with the SSP's wp_X[1] = 1 m
    assert mission.mission_of(ssp, {"guide.waypoints": "0.3,0,0", "guide.wp_count": "1"})["waypoints"] == [
        (1.0, 0.0, 0.0)]
    # the command line: --waypoints and --set give the same run, and --check judges the given ones
    for how in (["--waypoints", "0.3,0,0"], ["--set", "guide.waypoints=0.3,0,0"]):
        done = wcr("--stop-time", "20", "--step", "0.05", *how, "--check", "--output", str(tmp_path / "r.csv"))
        assert done.returncode == 0, done.stderr[-2000:]
        last = (tmp_path / "r.csv").read_text().splitlines()[-1].split(",")
        assert abs(float(last[1]) - 0.3) <= 0.005, (how, last[:3])


def test_an_fmus_own_unit_with_factor_0_is_refused_in_one_line_not_a_division_by_zero(tmp_path):
    # red team 12: an FMU whose UnitDefinitions give m a factor of 0, bound in m, ended in
    # "ZeroDivisionError: float division by zero" (the SSD's own units were checked, not the FMU's)
    import io
    from fmu_helpers import robot_fmu
    out = io.BytesIO()
    with zipfile.ZipFile(robot_fmu()) as src, zipfile.ZipFile(out, "w") as fmu:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'<BaseUnit m="1"/>', b'<BaseUnit m="1" factor="0"/>', 1)
                assert b'factor="0"' in data
            fmu.writestr(info, data)
    ssp = io.BytesIO()
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("resources/robot.fmu", out.getvalue())
    archive = ssp_read.Archive(ssp.getvalue(), "mine.ssp")
    with pytest.raises(CosimError) as refused:
        master._model(archive, "resources/robot.fmu", "component robot")
    assert str(refused.value) == ("component robot: resources/robot.fmu: its unit 'm' has factor 0.0: a unit's "
                                  "factor must be a finite number other than 0")


def test_wcr_cosim_warns_of_a_step_longer_than_the_controllers_are_checked_at():
    # red team 13: at 0.5 s the robot fell 1.3 m and the run ended in "no progress", naming no
    # cause; the controllers are checked up to 100 ms (met every number; 200 ms missed by 1.4 cm)
    long = wcr("--step", "0.5", "--stop-time", "1")
    assert long.returncode == 0, long.stderr
    warnings = [line for line in long.stderr.splitlines() if line.startswith("warning: ")]
    assert warnings == ["warning: --step 0.5 s is longer than the 100 ms the project's controllers are checked at "
                        "(tuned for 1-50 ms: their one-step-delayed loops lose the robot at long steps): a miss or a "
                        "stall of this run may be the step's"], long.stderr
    checked = wcr("--step", "0.1", "--stop-time", "1")
    assert checked.returncode == 0 and "warning" not in checked.stderr, checked.stderr
