"""What a user brings that we did not write, generated rather than hand-written (the red team's
round 11): FMUs for ``wcr simulate --fmu`` and SSP components whose model description points
outside the FMU or is malformed, unit conversions and linear and Integer mappings checked against
values computed here from the SSD's own numbers, a parameter given twice in one set, and an SSD's
DefaultExperiment stop time of 0. Each case was a traceback (exit 1), a silently wrong run or a
library loaded from outside the archive before its fix.

The FMUs are the test suite's own probes (tests/probe_fmu.c); nothing here comes from the
project's FMU builder or SSP writer."""
import contextlib
import io
import math
import re
import shutil
import zipfile

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import probe_fmu as P
from probe_fmu import probes  # noqa: F401  (the fixture)
from wcr import cli
from wcr.cosim import master
from wcr.cosim.errors import CosimError

GENERATED = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))


def _fmu(probes, md_text: str, library: str = "ProbeN") -> bytes:
    """An FMU of the probe's binary (as binaries/linux64/<library>.so) and ``md_text``."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("modelDescription.xml", md_text)
        z.write(probes["ProbeN"].parent / "probe.so", f"binaries/linux64/{library}.so")
    return out.getvalue()


def _md(identifier="ProbeN", version="2.0") -> str:
    return (P.model_description("ProbeN", "N", "N")
            .replace('modelIdentifier="ProbeN"', f'modelIdentifier="{identifier}"')
            .replace('fmiVersion="2.0"', f'fmiVersion="{version}"'))


def _two(a="ProbeN", b="ProbeN", conns=None, params_a="", params_b="", units="", connectors_a=None):
    comps = [("A", f"resources/{a}.fmu", connectors_a or P.probe_connectors(*P.VARIANTS[a]), params_a),
             ("B", f"resources/{b}.fmu", P.probe_connectors(*P.VARIANTS[b]), params_b)]
    return P.ssd(comps, "\n".join(conns or [P.connection("A", "y", "B", "u")]), units=units)


def _ssp(path, text, fmus: dict):
    """The archive at ``path``: the SSD ``text`` and ``fmus`` (member -> bytes or a path)."""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", text)
        for member, fmu in fmus.items():
            z.writestr(member, fmu if isinstance(fmu, bytes) else fmu.read_bytes())
    return path


def _refused(call, *args, **kw) -> str:
    with pytest.raises(CosimError) as info:
        call(*args, **kw)
    message = str(info.value)
    assert message and "\n" not in message
    return message


def _wcr(*argv):
    """(exit status, stdout, stderr) of the wcr command run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _one_refusal(err: str, command: str) -> str:
    """The one error line of a refused command: a refusal, not an unexpected error's type name."""
    lines = [line for line in err.splitlines() if ": error: " in line]
    assert len(lines) == 1, err
    assert "WCR_TRACEBACK" not in lines[0] and "Traceback" not in err, err
    assert lines[0].startswith(f"wcr {command}: error: ")
    return lines[0]


# --- the binary an FMU loads ------------------------------------------------------------------

OUTSIDE = ["{outside}", "../../../../../../..{outside}", "../outside", "a/b", "Probe N", "", "1abc", "Probe-N"]


@pytest.mark.parametrize("identifier", OUTSIDE)
def test_a_model_identifier_that_is_no_c_name_is_refused_and_no_library_outside_the_fmu_is_loaded(
        probes, tmp_path, identifier):
    # before: modelIdentifier="/tmp/x/outside" made fmpy load /tmp/x/outside.so (os.path.join of an
    # absolute name), and the system ran with a library that is not in the archive
    outside = tmp_path / "outside.so"
    shutil.copy(probes["ProbeN"].parent / "probe.so", outside)
    identifier = identifier.format(outside=str(outside)[:-3])
    fmu = _fmu(probes, _md(identifier))
    ssp = _ssp(tmp_path / "outside.ssp", _two(), {"resources/ProbeN.fmu": fmu})
    message = _refused(master.simulate, ssp, 0.02, 0.01)
    assert message == (f"component 'A': resources/ProbeN.fmu: its modelIdentifier {identifier!r} is not a C name "
                       f"(FMI 2.0), so it names no binary inside the FMU: refused")
    path = tmp_path / "outside.fmu"
    path.write_bytes(fmu)
    code, _, err = _wcr("simulate", "--fmu", str(path), "--stop-time", "0.02")
    assert code == 2
    assert _one_refusal(err, "simulate").endswith(f"its modelIdentifier {identifier!r} is not a C name (FMI 2.0), "
                                                  f"so it names no binary inside the FMU: refused")


@GENERATED
@given(identifier=st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7e, exclude_characters='<&"'), max_size=12))
def test_any_model_identifier_is_run_only_as_a_binary_inside_the_fmu(probes, tmp_path_factory, identifier):
    """Generated identifiers: a C name whose binary the FMU has runs; every other one is refused
    in one line before anything is loaded."""
    tmp = tmp_path_factory.mktemp("ident")
    c_name = re.fullmatch(r"[A-Za-z_]\w*", identifier, re.ASCII) is not None      # FMI 2.0: a C name
    library = identifier if c_name else "ProbeN"
    ssp = _ssp(tmp / "s.ssp", _two(), {"resources/ProbeN.fmu": _fmu(probes, _md(identifier), library)})
    if c_name:
        assert master.simulate(ssp, 0.02, 0.01, record=["B.n"])["B.n"][-1] == 2.0    # k 0 + 2 steps
    else:
        assert "is not a C name (FMI 2.0)" in _refused(master.load, ssp)


# --- an FMU brought to wcr simulate --------------------------------------------------------------

def _broken(md: str, how: str, at: int) -> str:
    """``md`` broken one way: cut at ``at``, another FMI version, no CoSimulation, a DTD."""
    if how == "cut":
        return md[:at]
    if how == "fmi1":
        return md.replace('fmiVersion="2.0"', 'fmiVersion="1.0"')
    if how == "fmi3":
        return md.replace('fmiVersion="2.0"', 'fmiVersion="3.0"')
    if how == "model exchange":
        return md.replace("<CoSimulation ", "<ModelExchange ")
    if how == "entity":
        return md.replace('<?xml version="1.0" encoding="UTF-8"?>',
                          '<?xml version="1.0"?><!DOCTYPE f [<!ENTITY e SYSTEM "file:///etc/passwd">]>')
    return md.replace("<ModelVariables>", "<ModelVariables><ScalarVariable/>")     # "variable"


@GENERATED
@given(how=st.sampled_from(["cut", "fmi1", "fmi3", "model exchange", "entity", "variable"]),
       at=st.integers(0, 1500))
def test_a_broken_fmu_given_to_wcr_simulate_is_refused_in_one_line_with_exit_2(probes, tmp_path_factory, how, at):
    # before: exit 1 with fmpy's XMLSyntaxError, ValidationError (many lines cut at 500
    # characters) or "AttributeError: 'NoneType' object has no attribute 'modelIdentifier'", and a
    # DTD's entities were read by fmpy
    fmu = tmp_path_factory.mktemp("broken") / "Broken.fmu"
    fmu.write_bytes(_fmu(probes, _broken(_md(), how, at)))
    code, out, err = _wcr("simulate", "--fmu", str(fmu), "--stop-time", "0.02")
    assert code == 2 and out == ""
    line = _one_refusal(err, "simulate")
    expected = {"fmi1": "not an FMI 2.0 FMU", "fmi3": "not an FMI 2.0 FMU", "entity": "a document type declaration",
                "model exchange": "not a co-simulation FMU", "variable": "its modelDescription.xml cannot be read"}
    assert expected.get(how, "") in line


@pytest.mark.parametrize("what", ["no binary", "not the robot"])
def test_an_fmu_without_this_platforms_binary_or_the_robots_outputs_is_refused_before_the_run(probes, tmp_path, what):
    # before: "Exception: Cannot find shared library ..." (exit 1); the probe ran to its end and
    # then "ValueError: no field of name S_f1" (exit 1)
    fmu = tmp_path / "Other.fmu"
    fmu.write_bytes(_fmu(probes, _md(), "Elsewhere" if what == "no binary" else "ProbeN"))
    code, out, err = _wcr("simulate", "--fmu", str(fmu), "--stop-time", "0.02")
    assert code == 2 and out == ""
    line = _one_refusal(err, "simulate")
    if what == "no binary":
        assert line.endswith(f"{fmu}: it has no binary for this platform (binaries/linux64/ProbeN.so)")
    else:
        assert line.endswith(f"{fmu}: not a robot FMU: it has no output X, Y, psi, S_f1, S_f2, S_f3, S_f4 (wcr "
                             "simulate runs WallClimbingRobot.fmu; run other FMUs in an SSP with wcr cosim)")
        assert "running" not in err            # refused before the run


# --- unit conversions and transformations, against the SSD's own numbers ---------------------------

FACTOR = st.floats(1e-6, 1e6).flatmap(lambda f: st.sampled_from([f, -f]))
OFFSET = st.floats(-1e3, 1e3)
EXPONENTS = {"force": 'kg="1" m="1" s="-2"', "length": 'm="1"'}


@GENERATED
@given(factor=FACTOR, offset=OFFSET, base=st.sampled_from(sorted(EXPONENTS)), c=st.floats(-1e3, 1e3),
       how=st.sampled_from(["convert", "linear", "suppress"]), lin=st.tuples(FACTOR, OFFSET))
def test_a_unit_the_ssd_defines_is_converted_by_its_factor_and_offset_or_refused_in_one_line(
        probes, tmp_path_factory, factor, offset, base, c, how, lin):
    """A.y in 'lbf', a unit only the SSD defines (generated factor, offset and base units), into
    B.u in N (the FMU's UnitDefinition): B.u = factor A.y + offset (SSP 1.0's conversion through SI),
    or a LinearTransformation's F A.y + O alone, or A.y with suppressUnitConversion; base units of
    a length are refused naming both units."""
    units = (f'<ssd:Units><ssc:Unit name="lbf"><ssc:BaseUnit {EXPONENTS[base]} factor="{factor!r}" '
             f'offset="{offset!r}"/></ssc:Unit></ssd:Units>')
    inner = f'<ssc:LinearTransformation factor="{lin[0]!r}" offset="{lin[1]!r}"/>' if how == "linear" else ""
    extra = ' suppressUnitConversion="true"' if how == "suppress" else ""
    text = _two("ProbeLbf", "ProbeN", [P.connection("A", "y", "B", "u", inner, extra)],
                params_a=P.inline_parameters({"c": ("Real", repr(c))}), units=units)
    tmp = tmp_path_factory.mktemp("units")
    ssp = _ssp(tmp / "u.ssp", text, {f"resources/{n}.fmu": probes[n] for n in ("ProbeLbf", "ProbeN")})
    if how == "convert" and base == "length":
        assert _refused(master.load, ssp) == ("connection A.y -> B.u: lbf into N: the units have different base "
                                              "units and cannot be converted (add an ssc:LinearTransformation, or "
                                              "suppressUnitConversion, if the connection is meant)")
        return
    expected = {"convert": factor * c + offset, "linear": lin[0] * c + lin[1], "suppress": c}[how]
    got = master.simulate(ssp, 0.02, 0.01, record=["A.y", "B.u"])
    assert got["A.y"][-1] == c
    assert math.isclose(got["B.u"][-1], expected, rel_tol=1e-14, abs_tol=1e-12)


@GENERATED
@given(k=st.integers(-5, 5), entries=st.dictionaries(st.integers(-5, 7), st.integers(-2 ** 31, 2 ** 31 - 1),
                                                     max_size=6))
def test_an_integer_mapping_delivers_each_value_through_its_entry_or_refuses_the_value_without_one(
        probes, tmp_path_factory, k, entries):
    """A.n = k + steps taken feeds B.i_in through a generated IntegerMappingTransformation: B.i_in
    is the entry of the last value delivered (k + 1, in the step from t = 0.01 s); a value with
    no entry is refused naming the connection, the time and the value."""
    mapping = "".join(f'<ssc:MapEntry source="{s}" target="{t}"/>' for s, t in entries.items())
    inner = f"<ssc:IntegerMappingTransformation>{mapping}</ssc:IntegerMappingTransformation>"
    text = _two(conns=[P.connection("A", "n", "B", "i_in", inner)], params_a=P.inline_parameters({"k": ("Integer", k)}))
    ssp = _ssp(tmp_path_factory.mktemp("imap") / "m.ssp", text, {"resources/ProbeN.fmu": probes["ProbeN"]})
    if not entries:
        assert "is not valid SSP 1.0" in _refused(master.load, ssp)     # a mapping needs an entry
        return
    missing = [(t, v) for t, v in ((0.0, k), (0.01, k + 1)) if v not in entries]
    if missing:
        t, v = missing[0]
        assert _refused(master.simulate, ssp, 0.02, 0.01) == (
            f"connection A.n -> B.i_in at t = {t:.9g} s: the value {v} has no entry in its Integer mapping")
        return
    assert master.simulate(ssp, 0.02, 0.01, record=["B.i_in"])["B.i_in"][-1] == entries[k + 1]


# --- parameter sets and the default experiment ---------------------------------------------------

@pytest.mark.parametrize("where", ["inline", "ssv"])
def test_a_parameter_given_twice_in_one_parameter_set_is_refused_naming_both_values(probes, tmp_path, where):
    # before: the second value silently won (B.c = 9)
    body = ('<ssv:Parameter name="c"><ssv:Real value="1"/></ssv:Parameter>'
            '<ssv:Parameter name="c"><ssv:Real value="9"/></ssv:Parameter>')
    pset = f'<ssv:ParameterSet version="1.0" name="p"{{ns}}><ssv:Parameters>{body}</ssv:Parameters></ssv:ParameterSet>'
    members = {"resources/ProbeN.fmu": probes["ProbeN"]}
    if where == "inline":
        params = (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>{pset.format(ns="")}'
                  f'</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')
        origin = "component 'B''s inline parameter set"
    else:
        params = ('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/b.ssv"/>'
                  '</ssd:ParameterBindings>')
        ns = ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        members["resources/b.ssv"] = ('<?xml version="1.0" encoding="UTF-8"?>' + pset.format(ns=ns)).encode()
        origin = "resources/b.ssv"
    ssp = _ssp(tmp_path / "twice.ssp", _two(params_b=params), members)
    assert _refused(master.load, ssp) == (f"{origin}: parameter 'c' is given twice in one parameter set ('1' and "
                                          f"'9'): give it once")
    once = _ssp(tmp_path / "once.ssp", _two(params_b=params).replace(
        '<ssv:Parameter name="c"><ssv:Real value="1"/></ssv:Parameter>', ""), members) if where == "inline" else None
    if once is not None:
        assert master.simulate(once, 0.01, 0.01, record=["B.y"])["B.y"][-1] == 9.0


@pytest.mark.parametrize("start", ["0", "5"])
def test_an_ssds_stop_time_of_0_is_refused_as_the_ssds_not_replaced_by_90_s(probes, tmp_path, start):
    # before: stopTime="0" counted as none given, and the run went from the start time to 90 s
    text = _two().replace('startTime="0" stopTime="1"', f'startTime="{start}" stopTime="0"')
    ssp = _ssp(tmp_path / "stop0.ssp", text, {"resources/ProbeN.fmu": probes["ProbeN"]})
    code, out, err = _wcr("cosim", str(ssp), "--step", "0.5")
    assert code == 2 and out == ""
    assert _one_refusal(err, "cosim") == (f"wcr cosim: error: stop time 0 s (the SSD's DefaultExperiment stopTime; "
                                          f"--stop-time gives another): it must be finite and after the start time "
                                          f"({start} s)")
    code, out, _ = _wcr("cosim", str(ssp), "--step", "0.5", "--stop-time", "6")
    assert code == 0 and out.startswith("t = 6 s;")
