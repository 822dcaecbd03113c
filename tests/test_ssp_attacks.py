"""SSP archives and command lines written to break the master (the red team's round): every one
ends in a CosimError or usage error of one line, before anything runs where it can, and nothing
that can be refused is run with a wrong value.

The FMUs are the test suite's own probes (tests/probe_fmu.c) and model descriptions written here;
each case was a traceback, a silently wrong run or a silent redefinition before its fix."""
import io
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import probe_fmu as P
from probe_fmu import probes  # noqa: F401  (the fixture)
from wcr import cli
from wcr.cosim import master, ssp_read
from wcr.cosim.errors import CosimError


def _two(a="ProbeN", b="ProbeN", conns=None, params_b="", units=""):
    comps = [("A", f"resources/{a}.fmu", P.probe_connectors(*P.VARIANTS[a]), ""),
             ("B", f"resources/{b}.fmu", P.probe_connectors(*P.VARIANTS[b]), params_b)]
    return P.ssd(comps, "\n".join(conns or [P.connection("A", "y", "B", "u")]), units=units)


def _ssp(tmp_path, probes, text, names=("ProbeN",), name="attack.ssp"):
    return P.write(tmp_path / name, text, {f"resources/{n}.fmu": probes[n] for n in names})


def _refused(call, *args, **kw):
    with pytest.raises(CosimError) as info:
        call(*args, **kw)
    message = str(info.value)
    assert "\n" not in message and message
    return message


def _fmu_with(probes, extra: list) -> bytes:
    """ProbeN.fmu with the members ``extra`` ((name, bytes)) appended."""
    out = io.BytesIO()
    with zipfile.ZipFile(probes["ProbeN"]) as src, zipfile.ZipFile(out, "w") as z:
        for info in src.infolist():
            z.writestr(info.filename, src.read(info))
        for name, data in extra:
            z.writestr(name, data)
    return out.getvalue()


def _set_encrypted_flag(data: bytes) -> bytes:
    """Every local and central header of a zip marked encrypted (general purpose bit 0)."""
    b = bytearray(data)
    for signature, offset in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):
        i = b.find(signature)
        while i >= 0:
            b[i + offset] |= 1
            i = b.find(signature, i + 4)
    return bytes(b)


# --- the archive -----------------------------------------------------------------------------

@pytest.mark.parametrize("order", [("resources/a", "resources/a/b"), ("resources/a/b", "resources/a")])
def test_an_fmu_member_that_is_both_a_file_and_a_folder_is_refused_in_one_line(probes, tmp_path, order):
    # before: with the file first, unpacking the second ended in a FileExistsError traceback
    ssp = tmp_path / "clash.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", _two())
        z.writestr("resources/ProbeN.fmu", _fmu_with(probes, [(n, b"x") for n in order]))
    message = _refused(master.simulate, ssp, 0.02, 0.01)
    assert "'resources/a' is both a file and a folder" in message


@pytest.mark.parametrize("where", ["ssp", "fmu"])
def test_an_encrypted_member_is_refused_in_one_line(probes, tmp_path, where):
    # before: zipfile's RuntimeError ("password required for extraction") ended in a traceback
    ssp = tmp_path / "encrypted.ssp"
    fmu = probes["ProbeN"].read_bytes()
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", _two())
        z.writestr("resources/ProbeN.fmu", _set_encrypted_flag(fmu) if where == "fmu" else fmu)
    if where == "ssp":
        ssp.write_bytes(_set_encrypted_flag(ssp.read_bytes()))
    assert "is encrypted: refused" in _refused(master.simulate, ssp, 0.02, 0.01)


NAMES = st.lists(st.sampled_from(["a", "a/b", "a/b/c", "./a", "a/", "a/b/", "b", "b/a", "a//b", "c/./a"]),
                 min_size=1, max_size=5)


@pytest.mark.filterwarnings("ignore:Duplicate name")
@settings(max_examples=60, deadline=None)
@given(names=NAMES, encrypted=st.booleans())
def test_any_layout_of_member_names_opens_or_is_refused_in_one_line(names, encrypted, tmp_path_factory):
    """Generated archives of clashing names (files, folders, './', '//' and an encryption flag):
    Archive either opens them with one member per name, no name both a file and a folder, or
    says why not in one line; it never raises anything else."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for i, name in enumerate(names):
            z.writestr(name, b"" if name.endswith("/") else bytes([i]))
    data = _set_encrypted_flag(out.getvalue()) if encrypted else out.getvalue()
    try:
        archive = ssp_read.Archive(data, "generated.ssp")
    except CosimError as exc:
        assert "\n" not in str(exc)
        return
    assert not encrypted
    files = {n for n, info in archive.members.items() if not info.is_dir()}
    folders = {"/".join(n.split("/")[:i]) for n in archive.members for i in range(1, n.count("/") + 1)}
    assert not files & folders
    for name in files:
        assert archive.read(name, "test") in {bytes([i]) for i in range(len(names))}


# --- values a connection or binding makes non-finite -------------------------------------------

LBF = '<ssd:Units><ssc:Unit name="lbf"><ssc:BaseUnit kg="1" m="1" s="-2" factor="{f}"/></ssc:Unit></ssd:Units>'


@pytest.mark.parametrize("how", ["transformation", "conversion"])
def test_a_connection_that_makes_a_value_infinite_is_refused_naming_it(probes, tmp_path, how):
    # before: numpy warned on stderr, B.u received inf and the run ended with status 0
    if how == "transformation":
        text, names = _two(conns=[P.connection("A", "y", "B", "u", '<ssc:LinearTransformation factor="1e308"/>')]), ("ProbeN",)
    else:
        text, names = _two("ProbeLbf", "ProbeN", units=LBF.format(f="1e308")), ("ProbeLbf", "ProbeN")
    ssp = _ssp(tmp_path, probes, text, names)
    assert master.simulate(ssp, 0.02, 0.01, parameters={"A.c": 1e-10})["B.u"][-1] == pytest.approx(
        1e-10 * 1e308, rel=1e-12)      # finite values still pass: 1e298 N
    message = _refused(master.simulate, ssp, 0.02, 0.01, parameters={"A.c": 1e10})
    assert message.startswith("connection A.y -> B.u at t = 0 s:") and "inf" in message


def test_a_bound_value_whose_unit_conversion_overflows_is_refused(probes, tmp_path):
    # before: 1e308 kN was set as c = inf N and read back as B.y = inf with status 0
    params = P.inline_parameters({"c": ("Real", "1e308")}).replace('value="1e308"', 'value="1e308" unit="kN"')
    ssp = _ssp(tmp_path, probes, _two(params_b=params))
    assert "1e308 kN is not a finite number in N" in _refused(master.load, ssp)
    ok = _ssp(tmp_path, probes, _two(params_b=params.replace("1e308", "2.5")), name="ok.ssp")
    assert master.simulate(ok, 0.01, 0.01, record=["B.y"])["B.y"][0] == pytest.approx(2500.0, rel=1e-15)


# --- definitions given twice ---------------------------------------------------------------------

def test_a_unit_defined_twice_or_otherwise_in_a_parameter_set_is_refused(probes, tmp_path):
    # before: the last definition silently won (1 lbf became 3 N)
    twice = LBF.format(f="2").replace("</ssd:Units>", LBF.format(f="3")[len("<ssd:Units>"):])
    ssp = _ssp(tmp_path, probes, _two("ProbeLbf", "ProbeN", units=twice), ("ProbeLbf", "ProbeN"))
    assert "unit 'lbf' is defined twice" in _refused(master.load, ssp)
    ssv_units = '<ssv:Units><ssc:Unit name="lbf"><ssc:BaseUnit kg="1" m="1" s="-2" factor="3"/></ssc:Unit></ssv:Units>'
    params = P.inline_parameters({"gain": ("Real", "1")}).replace("</ssv:Parameters>", "</ssv:Parameters>" + ssv_units)
    ssp = _ssp(tmp_path, probes, _two("ProbeLbf", "ProbeN", params_b=params, units=LBF.format(f="2")),
               ("ProbeLbf", "ProbeN"), name="redefined.ssp")
    assert "unit 'lbf' is defined otherwise than before" in _refused(master.load, ssp)


def test_a_connector_declared_twice_is_refused(probes, tmp_path):
    # before: the second declaration silently replaced the first
    text = _two().replace("<ssd:Connectors>", '<ssd:Connectors><ssd:Connector name="u" kind="output"><ssc:Real/>'
                                               '</ssd:Connector>', 1)
    assert "connector 'u' is declared twice" in _refused(master.load, _ssp(tmp_path, probes, text))


# --- FMUs the master cannot run ------------------------------------------------------------------

def _md_only(variables: str, version="2.0") -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("modelDescription.xml", f'<?xml version="1.0"?><fmiModelDescription fmiVersion="{version}" '
                   f'modelName="S" guid="{{s}}"><CoSimulation modelIdentifier="S"/><ModelVariables>{variables}'
                   f'</ModelVariables><ModelStructure/></fmiModelDescription>')
    return out.getvalue()


def test_a_string_connection_is_refused_before_anything_runs(tmp_path):
    # before: KeyError 'String' in the master's exchange vectors (a traceback)
    md = _md_only('<ScalarVariable name="s" valueReference="0" causality="output" variability="discrete" '
                  'initial="exact"><String start="x"/></ScalarVariable><ScalarVariable name="r" valueReference="1" '
                  'causality="input" variability="discrete"><String start=""/></ScalarVariable>')
    text = P.ssd([("A", "resources/S.fmu", "", ""), ("B", "resources/S.fmu", "", "")],
                 P.connection("A", "s", "B", "r")).replace("<ssd:Connectors></ssd:Connectors>", "")
    ssp = tmp_path / "string.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", text)
        z.writestr("resources/S.fmu", md)
    assert "String connections are not supported" in _refused(master.simulate, ssp, 0.02, 0.01)


def test_an_fmi_1_fmu_is_named_as_such(tmp_path):
    # before: fmpy's "int() argument must be ... not 'NoneType'"
    text = P.ssd([("A", "resources/S.fmu", "", "")], "").replace("<ssd:Connectors></ssd:Connectors>", "")
    ssp = tmp_path / "fmi1.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", text)
        z.writestr("resources/S.fmu", _md_only("", "1.0"))
    assert "is not an FMI 2.0 FMU" in _refused(master.load, ssp) and "'1.0'" in _refused(master.load, ssp)


# --- the run's length and what it records -------------------------------------------------------

def test_the_number_of_steps_is_whole_and_bounded():
    assert master.steps(0.0, 90.0, 0.01) == 9000          # 90 / 0.01, rounding of 0.01 absorbed
    assert master.steps(0.5, 71.29, 0.01) == 7079
    for start, stop, step in [(0, 1.05, 0.1), (0, 0.5, 1.0), (0, 1e300, 0.01), (0, 0.05, 1e-300)]:
        _refused(master.steps, start, stop, step, 10)
    _refused(master.steps, 0, 1e5, 1e-3, 1000)            # 1e8 steps x 1001 values > MAX_VALUES
    # before: from t = 1e20 s, t + 0.01 s == t: every step of the run was at the same time
    assert "would not advance" in _refused(master.steps, 1e20, 1e20 + 2 ** 20, 1.0)
    assert master.steps(1e6, 1e6 + 1.0, 1e-3) == 1000     # 1e6 s resolves 1.2e-10 s: fine


def _cli(capsys, *args):
    """`wcr cosim ARGS` in this process: exit code and stderr lines, less the first line that says
    which SSP runs ("wcr cosim: running PATH", issue 25)."""
    code = cli.main(["cosim", *map(str, args)])
    err = capsys.readouterr().err.strip().splitlines()
    if err and err[0].startswith("wcr cosim: running "):
        err = err[1:]
    return code, err


@pytest.mark.parametrize("args, expected", [
    (("--stop-time", "1.05", "--step", "0.1"), "not a whole number of steps"),   # before: ended at 1 s, exit 0
    (("--stop-time", "0.5", "--step", "1"), "not a whole number of steps"),      # before: no step, exit 0
    (("--stop-time", "1e300"), "more than"),                                    # before: ValueError traceback
    (("--record", "A.y,A.y"), "cannot record 'A.y' twice"),                     # before: ValueError traceback
    (("--record", "A.y,A.y", "--master", "fmpy"), "cannot record 'A.y' twice"),
    (("--output", "/dev/null/x.csv"), "is a file, not a folder"),               # before: after the run, a traceback
])
def test_wcr_cosim_mistakes_end_in_one_line_and_exit_2(probes, tmp_path, capsys, args, expected):
    ssp = _ssp(tmp_path, probes, _two())
    code, err = _cli(capsys, ssp, "--stop-time", "0.02", *args)
    assert code == 2 and len(err) == 1 and expected in err[0], err


def test_wcr_cosim_says_in_one_line_when_its_output_cannot_be_written(probes, tmp_path, capsys):
    ssp = _ssp(tmp_path, probes, _two())
    (tmp_path / "out.csv").mkdir()                 # a folder where the file would go
    code, err = _cli(capsys, ssp, "--stop-time", "0.02", "--output", tmp_path / "out.csv")
    assert code == 2 and len(err) == 1 and "a folder, not a file" in err[0], err
    code, err = _cli(capsys, ssp, "--stop-time", "0.02", "--output", tmp_path / "ok.csv", "--record", "A.x")
    assert code == 0
    assert np.loadtxt(tmp_path / "ok.csv", delimiter=",", skiprows=1).shape == (3, 2)


# --- names with dots ----------------------------------------------------------------------------

def test_a_component_whose_name_has_a_dot_runs_and_is_set_and_recorded(probes, tmp_path, capsys):
    # before: the default record failed on its own names ("cannot record 'a.b.u'"), so the system
    # could not run at all, and --set a.b.c=2 was "not 'component.variable'"
    text = _two().replace('name="A"', 'name="a.b"').replace('startElement="A"', 'startElement="a.b"')
    ssp = _ssp(tmp_path, probes, text)
    r = master.simulate(ssp, 0.02, 0.01, parameters={"a.b.c": 2.0})
    assert r["a.b.y"][-1] == 2.0 and r["B.u"][-1] == 2.0         # y = c + gain u, u = 0; B.u = a.b.y
    code, err = _cli(capsys, ssp, "--stop-time", "0.02", "--set", "a.b.c=3", "--record", "a.b.y, B.u",
                     "--output", tmp_path / "dots.csv")
    assert code == 0, err
    assert np.loadtxt(tmp_path / "dots.csv", delimiter=",", skiprows=1)[-1].tolist() == [0.02, 3.0, 3.0]


def test_a_name_two_components_could_own_is_refused_as_ambiguous():
    class M:
        def __init__(self, *names):
            self.variables = dict.fromkeys(names)
    components = {"a": M("b.c", "x"), "a.b": M("c", "y")}
    assert master.split_name("a.x", components) == ("a", "x")
    assert master.split_name("a.b.y", components) == ("a.b", "y")
    assert master.split_name("a.b.z", components) == ("a.b", "z")      # unknown variable: named later
    assert master.split_name("q.x", components) is None
    assert "rename one of the components" in _refused(master.split_name, "a.b.c", components)
