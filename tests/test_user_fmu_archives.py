"""FMU archives a user brings outside an SSP, read by the rules the SSP reader applies to an SSP's
FMUs (wcr.cosim.ssp_read): ``wcr simulate --fmu F`` unpacks only what F needs to run here, each
member under the caps on its inflated size and compression ratio; ``wcr cosim DIR`` checks a
user's own FMU in DIR (no DTD) before fmpy's parser, which resolves an internal DTD's entities,
reads it. Both were found by the red team's round 11 and fixed in round 11b."""
import zipfile
from pathlib import Path

import pytest

from fmu_helpers import robot_fmu
from test_user_mistakes import assert_refused, left_behind, wcr
from wcr import cli
from wcr.cosim import ssp_read
from wcr.fmi import runner

MiB = 2 ** 20


def _robot_with(path, member: str, zeros: int):
    """The robot FMU with one more member ``member`` of ``zeros`` zero bytes, deflated."""
    with zipfile.ZipFile(robot_fmu()) as src, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            out.writestr(info, src.read(info.filename))
        with out.open(member, "w", force_zip64=True) as f:
            for _ in range(zeros // MiB):
                f.write(bytes(MiB))
    return path


def _sizes(folder) -> dict:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*")) if p.is_file()}


def test_wcr_simulate_unpacks_of_a_users_fmu_only_what_it_runs_and_nothing_of_a_huge_documentation_member(tmp_path):
    # before: fmpy's extract wrote every member: 1 GiB of zeros under documentation/ (1.9 MB
    # compressed) filled the temporary folder (842 MB seen there while the run started)
    fmu = _robot_with(tmp_path / "robot_with_docs.fmu", "documentation/zeros.bin", 64 * MiB)
    checked = cli._fmu_file(str(fmu))
    written = _sizes(Path(runner.unpack(checked)[0]))
    with zipfile.ZipFile(fmu) as z:
        expected = {i.filename: i.file_size for i in z.infolist() if not i.is_dir() and ssp_read.needed(i.filename)}
    assert written == expected
    assert not any(name.startswith("documentation/") for name in written)
    assert sum(written.values()) < 16 * MiB        # the robot FMU's members: about 3 MB


def test_wcr_simulate_refuses_a_users_fmu_with_a_zip_bomb_among_its_resources_in_one_line_leaving_nothing(tmp_path):
    # 8 MiB of zeros in resources/ (which the FMU's binary may read) compress about 1000 times:
    # the SSP reader's MAX_RATIO (200) refuses it before more than RATIO_FLOOR bytes are written
    fmu = _robot_with(tmp_path / "bomb.fmu", "resources/zeros.bin", 8 * MiB)
    with zipfile.ZipFile(fmu) as z:
        compressed = z.getinfo("resources/zeros.bin").compress_size
    done = wcr(tmp_path, "simulate", "--fmu", fmu, "--stop-time", "0.1")
    assert_refused(done)
    assert done.stderr.strip().splitlines()[-1] == (
        f"wcr simulate: error: {fmu}: 'resources/zeros.bin' inflates more than 200 times ({compressed} bytes "
        "compressed): refused as a zip bomb")
    assert left_behind(tmp_path) == []


def test_the_python_api_refuses_a_zip_bomb_in_a_users_fmu_as_the_command_does(tmp_path, monkeypatch):
    # wcr.fmi.runner.simulate_fmu called from a user's script unpacked with fmpy's extract (every
    # member, uncapped) until every FMU went through wcr.fmi.archive: the same one-line refusal as
    # wcr simulate's, a ValueError, and nothing of it left in the temporary folder (a private one
    # for this call: builds in other processes make wcr_fmu_* folders in the shared one)
    import tempfile
    fmu = _robot_with(tmp_path / "bomb.fmu", "resources/zeros.bin", 8 * MiB)
    with zipfile.ZipFile(fmu) as z:
        compressed = z.getinfo("resources/zeros.bin").compress_size
    private = tmp_path / "tmp"
    private.mkdir(mode=0o700)
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    with pytest.raises(ValueError) as refused:
        runner.simulate_fmu(fmu, stop_time=0.1, output_interval=0.01)
    assert str(refused.value) == (f"{fmu}: 'resources/zeros.bin' inflates more than 200 times ({compressed} "
                                  "bytes compressed): refused as a zip bomb")
    assert list(private.iterdir()) == []


def _robot_with_members(path, extra):
    """The robot FMU with the members ``extra``: (name, bytes, unix mode or None) each."""
    import warnings
    with zipfile.ZipFile(robot_fmu()) as src, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            out.writestr(info, src.read(info.filename))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # zipfile warns of a name given twice
            for name, data, mode in extra:
                info = zipfile.ZipInfo(name)
                if mode is not None:
                    info.external_attr = mode << 16
                out.writestr(info, data)
    return path


def test_members_an_fmu_never_writes_here_are_not_refused_for_their_kind_but_those_it_runs_with_are(tmp_path):
    # fmpy's extract accepted an FMU with a macOS framework's symbolic link and a source file twice;
    # so does the unpack of every FMU (they are never written); in binaries/<this platform>/ the
    # same link is refused, and a name leaving the archive is refused wherever it is
    import stat
    kept = _robot_with_members(tmp_path / "mac.fmu", [
        ("binaries/darwin64/Lib.framework/Lib", b"Versions/Current/Lib", stat.S_IFLNK | 0o777),
        ("sources/a.c", b"int a;", None), ("sources/a.c", b"int b;", None)])
    start = runner.simulate_fmu(robot_fmu(), stop_time=0.1, output_interval=0.05)
    again = runner.simulate_fmu(kept, stop_time=0.1, output_interval=0.05)
    assert start.tobytes() == again.tobytes()
    import fmpy
    link = f"binaries/{fmpy.platform}/libextra.so"
    refused = _robot_with_members(tmp_path / "link.fmu", [(link, b"libextra.so.1", stat.S_IFLNK | 0o777)])
    with pytest.raises(ValueError, match=f"{refused}: member '{link}' is a symbolic link: refused"):
        runner.simulate_fmu(refused, stop_time=0.1, output_interval=0.05)
    outside = _robot_with_members(tmp_path / "dots.fmu", [("documentation/../../evil.txt", b"x", None)])
    with pytest.raises(ValueError, match="is not a relative name inside the archive: refused"):
        runner.simulate_fmu(outside, stop_time=0.1, output_interval=0.05)


def test_the_users_fmu_as_unpacked_by_the_ssp_readers_rule_runs_as_the_robot_fmu_does(tmp_path):
    # the rule keeps what the FMU runs with: the same pose, bitwise, as the robot FMU unpacked by
    # fmpy's extract (the suite's build)
    fmu = _robot_with(tmp_path / "robot_with_docs.fmu", "documentation/zeros.bin", 2 * MiB)
    done = wcr(tmp_path, "simulate", "--fmu", fmu, "--case", "1", "--stop-time", "0.2")
    ours = wcr(tmp_path, "simulate", "--fmu", robot_fmu(), "--case", "1", "--stop-time", "0.2")
    assert done.returncode == 0 and ours.returncode == 0, done.stderr + ours.stderr
    assert done.stdout == ours.stdout and done.stdout.startswith("time = 0.2  X = ")


# --- wcr cosim DIR with a user's own FMU in DIR ---------------------------------------------------

DOCTYPES = ['<!DOCTYPE fmiModelDescription SYSTEM "file:///etc/passwd">',
            '<!DOCTYPE fmiModelDescription [<!ENTITY secret SYSTEM "file:///etc/passwd">]>',
            '<!DOCTYPE fmiModelDescription [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>']


def _guide_with_doctype(path, doctype: str):
    """Our guide's model description with ``doctype``, as an FMU of the user's own (without our
    private wcr copy, so not one of this project's FMUs)."""
    guide = robot_fmu().parent / "WaypointGuide.fmu"
    with zipfile.ZipFile(guide) as src, zipfile.ZipFile(path, "w") as out:
        md = src.read("modelDescription.xml").decode()
        at = md.index("<fmiModelDescription")
        md = md[:at] + doctype + "\n" + md[at:]
        out.writestr("modelDescription.xml", md)
        for info in src.infolist():
            if info.filename != "modelDescription.xml" and not info.filename.startswith("resources/wcr_"):
                out.writestr(info, src.read(info.filename))
    return path


@pytest.fixture
def folder_with(tmp_path):
    from test_controller_contract import _folder_with
    return lambda replacements: _folder_with(tmp_path, replacements)


@pytest.mark.parametrize("doctype", DOCTYPES, ids=["external-dtd", "external-entity", "entity-expansion"])
def test_wcr_cosim_refuses_a_users_fmu_with_a_dtd_in_one_line_before_fmpy_parses_it(tmp_path, folder_with,
                                                                                     monkeypatch, doctype):
    # before: mission._fit_users_fmus read it with fmpy's read_model_description (lxml's defaults),
    # wrote closed_loop.ssp, and only the master refused its DTD
    import fmpy

    from wcr.cosim import mission
    folder = folder_with({"WaypointGuide.fmu": _guide_with_doctype(tmp_path / "mine.fmu", doctype)})
    guide = folder / "WaypointGuide.fmu"
    expected = (f"{guide} (your own guide): its modelDescription.xml has a document type declaration "
                "(<!DOCTYPE ...>, which entity bombs and external entities need and FMI files do not use): refused")
    parsed = []
    monkeypatch.setattr(fmpy, "read_model_description", lambda *a, **k: parsed.append(a) or pytest.fail("parsed"))
    with pytest.raises(ValueError) as info:
        mission.write(build_dir=folder)
    assert str(info.value) == expected and parsed == []
    assert not (folder / mission.SSP_NAME).exists()
    monkeypatch.undo()
    done = wcr(tmp_path, "cosim", folder, "--stop-time", "0.1")
    assert_refused(done)
    assert done.stderr.strip().splitlines()[-1] == f"wcr cosim: error: {expected}"
    assert not (folder / mission.SSP_NAME).exists()


def test_an_fmu_whose_binary_cannot_load_is_refused_with_the_guards_reason_in_one_line(tmp_path):
    # red team 12: the robot FMU without pythonfmu's binary behind the guard ended in
    # "error: Exception: Failed to instantiate model" and exit 1 (the unexpected-error path): the
    # guard's own reason reached the log and was dropped
    with zipfile.ZipFile(robot_fmu()) as src, zipfile.ZipFile(tmp_path / "nolib.fmu", "w") as out:
        for info in src.infolist():
            if not info.filename.endswith("_pythonfmu.so"):
                out.writestr(info, src.read(info.filename))
    done = wcr(tmp_path, "simulate", "--fmu", tmp_path / "nolib.fmu", "--case", "1", "--stop-time", "0.1")
    assert_refused(done, f"{tmp_path / 'nolib.fmu'}: could not be instantiated: fmi2Instantiate failed: cannot load "
                         "pythonfmu's binary:", "WallClimbingRobot_pythonfmu.so: cannot open shared object file")
    with pytest.raises(ValueError, match="could not be instantiated: fmi2Instantiate failed: cannot load pythonfmu's"):
        runner.simulate_fmu(tmp_path / "nolib.fmu", stop_time=0.1, output_interval=0.05)


def test_an_fmu_without_its_code_says_no_compile_is_coming_before_its_refusal(tmp_path):
    # red team 12: with its resources' code archive removed, wcr simulate first said "compiling the
    # model for this machine, once: about 15 s", then refused the FMU
    with zipfile.ZipFile(robot_fmu()) as src, zipfile.ZipFile(tmp_path / "nocode.fmu", "w") as out:
        for info in src.infolist():
            if not (info.filename.startswith("resources/wcr_") and info.filename.endswith(".zip")):
                out.writestr(info, src.read(info.filename))
    done = wcr(tmp_path, "simulate", "--fmu", tmp_path / "nocode.fmu", "--case", "1", "--stop-time", "0.1")
    assert_refused(done, "nocode.fmu: could not be instantiated:")
    assert "compiling" not in done.stderr
