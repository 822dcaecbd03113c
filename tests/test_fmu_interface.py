"""The built FMU's description: the specification's names, units, structure, and validators."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from wcr import __version__
from wcr.fmi.variables import ROBOT_VARIABLES

from fmu_helpers import robot_fmu

# The names of the specification's Section 9, written out here on purpose: the test compares the
# variable table against the specification, not against itself.
SPEC_INPUTS = {"u_r1": "N.m", "u_r2": "N.m", "u_r3": "N.m", "u_r4": "N.m", "F_a": "N", "F_dX": "N", "F_dY": "N"}
SPEC_OUTPUTS = {"X": "m", "Y": "m", "psi": "rad", "v_x": "m/s", "v_y": "m/s", "omega": "rad/s",
                **{f"omega_r{i}": "rad/s" for i in range(1, 5)},
                **{f"s_{a}{i}": "m/s" for a in "xy" for i in range(1, 5)},
                **{f"F_{a}{i}": "N" for a in ("N", "x", "y") for i in range(1, 5)},
                "a_x": "m/s2", "a_y": "m/s2"}
# Published beyond the specification, for controllers: each wheel's friction use S_f(s_i).
EXTRA_OUTPUTS = {f"S_f{i}": "1" for i in range(1, 5)}
OUTPUTS = {**SPEC_OUTPUTS, **EXTRA_OUTPUTS}
SPEC_PARAMETERS = {"b": "m", "l_f": "m", "l_r": "m", "H": "m", "r": "m", "c_r": "N.m.s/rad",
                   "J_r": "kg.m2", "mu_r": "1", "mu_s": "1", "m": "kg", "I_z": "kg.m2",
                   "g": "m/s2", "k_s": "s/m", "rtol": "1",
                   **{f"{s}_start": u for s, u in [("X", "m"), ("Y", "m"), ("psi", "rad"), ("v_x", "m/s"),
                                                   ("v_y", "m/s"), ("omega", "rad/s")]},
                   **{f"omega_r{i}_start": "rad/s" for i in range(1, 5)}}


@pytest.fixture(scope="module")
def md():
    return read_model_description(str(robot_fmu()))


def test_fmpy_validate_finds_no_problem():
    assert validate_fmu(str(robot_fmu())) == []


def test_fmu_manipulation_toolbox_finds_it_compliant():
    out = subprocess.run([sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmutool", "-input",
                          str(robot_fmu()), "-check"], capture_output=True, text=True, timeout=120)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text
    assert "compliant" in text.lower() and "not compliant" not in text.lower(), text


def test_every_specified_variable_is_present_with_its_causality_and_unit(md):
    by_name = {v.name: v for v in md.modelVariables}
    for table, causality in ((SPEC_INPUTS, "input"), (OUTPUTS, "output"), (SPEC_PARAMETERS, "parameter")):
        for name, unit in table.items():
            assert name in by_name, name
            v = by_name[name]
            assert v.causality == causality, name
            assert v.unit == unit, name
            assert v.description, name
    assert by_name["paper_signs"].type == "Boolean" and by_name["paper_signs"].start == "false"
    assert by_name["F_a"].start == "51.5"
    assert by_name["rtol"].start == "1e-06"


def test_every_real_has_a_declared_unit_and_the_table_matches_the_description(md):
    declared = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit in declared, v.name
    assert [v.name for v in md.modelVariables] == [v.name for v in ROBOT_VARIABLES]


def test_model_structure_lists_outputs_and_initial_unknowns_with_dependencies(md):
    outputs = [u.variable.name for u in md.outputs]
    assert set(OUTPUTS) | {"message"} == set(outputs)
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert set(initial) == set(OUTPUTS)
    assert initial["X"] == {"X_start"}
    assert {"F_a", "H", "psi_start", "omega_r1_start"} <= initial["F_N1"]
    calculated = {v.name for v in md.modelVariables if v.initial == "calculated"}
    assert calculated == set(OUTPUTS)


def test_description_names_the_version_and_variant_and_declares_a_default_experiment(md):
    assert md.version == __version__
    assert "paper_signs" in md.description
    assert md.defaultExperiment.startTime == "0" and md.defaultExperiment.stopTime == "20"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_the_fmu_carries_its_own_privately_named_copy_of_wcr_as_one_checked_archive():
    import hashlib
    import io
    from wcr.fmi.build import module_closure, PACKAGE_DIR
    with zipfile.ZipFile(robot_fmu()) as z:
        names = z.namelist()
        module = z.read("resources/slavemodule.txt").decode().strip()
        script = z.read(f"resources/{module}.py").decode()
        archives = [n for n in names if n.startswith("resources/wcr_") and n.endswith(".zip")]
        assert len(archives) == 1
        data = z.read(archives[0])
    private = archives[0][len("resources/"):-len(".zip")]
    assert private != "wcr" and f'CORE = "{private}"' in script
    assert f'SOURCES = "{hashlib.sha256(data).hexdigest()}"' in script
    with zipfile.ZipFile(io.BytesIO(data)) as inner:
        packed = {info.filename: inner.read(info) for info in inner.infolist()}
        kinds = {info.filename: info.compress_type for info in inner.infolist()}
    # zipimport reads host_env.py before zlib may be loaded: stored; the rest deflated
    assert kinds.pop("fmi/host_env.py") == zipfile.ZIP_STORED
    assert set(kinds.values()) == {zipfile.ZIP_DEFLATED}
    closure = {p.relative_to(PACKAGE_DIR).as_posix(): p.read_bytes()
               for p in module_closure(("fmi.robot_slave", "fmi.code_cache", "fmi.host_env"))}
    from wcr.fmi.code_cache import installed_pythonfmu      # not the module loaded as pythonfmu: an
    # FMU run in this process before may have loaded a copy from its folder (gone since)
    bundled = {f"pythonfmu/{p.name}": p.read_bytes() for p in installed_pythonfmu().glob("*.py")}
    compiled = {n: d for n, d in packed.items() if n.startswith("solver/_radau_aot.")}
    assert {n: d for n, d in packed.items() if n not in compiled} == {**closure, **bundled}
    assert "physics/model.py" in packed and "pythonfmu/fmi2slave.py" in packed
    # the compiled model inside it, with the digest the script checks it against
    assert len(compiled) == 1 and all(hashlib.sha256(d).hexdigest() in script for d in compiled.values())
    # nothing of the copy or of pythonfmu's package beside it
    assert [n for n in names if n.startswith((f"resources/{private}/", "resources/pythonfmu/"))] == []


@pytest.mark.parametrize("name", ["MotionController", "WaypointGuide", "AdhesionController"])
def test_controller_fmus_validate_and_carry_units(name):
    from wcr.fmi.build import ensure_all
    fmu = next(f for f in ensure_all() if f.stem == name)
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.version == __version__
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit, v.name
