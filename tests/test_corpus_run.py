"""End to end on the real CL corpus (../shared/corpus/cl and cl-2, the same way): every
file is either converted or stopped with an error that names its line; never a
traceback. LinuxCNC programs must pass LinuxCNC's own interpreter."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from helpers import CORPUS, corpus_files, need_corpus, run_cli

# Files a 3-axis machine must convert (3-axis toolpaths, supported statements only).
THREE_AXIS_CONVERTS = {
    "nx_humman_10_KONTUR_125_N2_162.cls",
    "swcam_aamorim_manufacture3-bottom.apt",
    "creo_michahofft_schruppen_1.ncl.1",
    "creo_michahofft_bohren_1.ncl.8",
    "creo_saclayan_op010.ncl.1",
    "autodesk_iso4343_kukafdm_1001.apt",
}
FIVE_AXIS = {
    "nx_humman_ust_a.cls",
    "nx_humman_ust_a2.cls",
    "nx_userfour_APT_Project2.txt",
    "nx_userfour_APT_Variable_Axis.txt",
    "swcam_aamorim_Telemecanique-Tilt-Support1.apt",
    "nx_humman_TORETC_250_BOK.cls",
}
# the same for ../shared/corpus/cl-2
THREE_AXIS_CONVERTS_2 = {
    "autodesk_kukafdm_chuck.apt", "catia_karlo_DEMO4_deepdrill.txt",
    "nx_humman_1_KONTUR_NAR_40_N2.cls", "nx_humman_3_PAZ_125_N2.cls",
    "nx_humman_4_SVERL_63_N2.cls", "nx_humman_cutcom.clsf", "nx_humman_deep_drill.clsf",
    "nx_humman_standart_drill.clsf", "swcam_aamorim_Interface-glue.apt",
    "swcam_aamorim_RotateThick.apt", "swcam_aamorim_SlewMachine.apt",
}
FIVE_AXIS_2 = {
    "catia_liubaishuo_peening.aptsource", "nx_humman_TORETC_250_TORETC.cls",
    "swcam_aamorim_boss.apt",
}
CORPUS_2 = CORPUS.with_name("cl-2")
LOCATED_ERROR = re.compile(r"^(?P<file>.+?):(?P<line>\d+)(:\d+)?: error: .+")


def _names() -> list[str]:
    """"cl/NAME" and "cl-2/NAME" of every corpus file."""
    names = [f"cl/{p.name}" for p in corpus_files()]
    if CORPUS_2.is_dir():
        names += [f"cl-2/{p.name}" for p in sorted(CORPUS_2.iterdir())
                  if p.is_file() and p.name != "SOURCES.md"]
    return names or ["<no corpus>"]


def _path(entry: str) -> Path:
    folder, name = entry.split("/", 1)
    return (CORPUS if folder == "cl" else CORPUS_2) / name


def _check_outcome(res: subprocess.CompletedProcess, path: Path) -> bool:
    """True if converted; otherwise assert a clean, located error."""
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    if res.returncode == 0:
        assert res.stdout.strip(), f"{path.name}: empty program"
        return True
    assert res.returncode == 2, res.stderr[-3000:]
    assert res.stdout == ""
    errors = [m for m in map(LOCATED_ERROR.match, res.stderr.splitlines()) if m]
    assert errors, f"{path.name}: no file:line: error in\n{res.stderr[-3000:]}"
    assert Path(errors[0]["file"]).name == path.name
    assert int(errors[0]["line"]) >= 1
    return False


@pytest.mark.parametrize("entry", _names())
def test_corpus_file_on_generic_3axis(entry: str):
    need_corpus()
    path = _path(entry)
    name = path.name
    # --spindle, --tool: a few files start no spindle and load no tool (errors without them,
    # issue 8 findings 7 and 2)
    res = run_cli("run", str(path), "--machine", "generic-3axis", "-q", "--spindle", "10000",
                  "--tool", "1")
    converted = _check_outcome(res, path)
    if name in THREE_AXIS_CONVERTS | THREE_AXIS_CONVERTS_2:
        assert converted, res.stderr[-3000:]
    if name in FIVE_AXIS | FIVE_AXIS_2:
        assert not converted, "a tilted tool axis cannot be reached on a 3-axis machine"


def _rs274(program: str, tmp_path: Path) -> subprocess.CompletedProcess:
    ngc = tmp_path / "program.ngc"
    ngc.write_text(program)
    tools = tmp_path / "tools.tbl"
    tools.write_text("".join(f"T{t} P{t} D10.0 Z50.0 ;tool {t}\n" for t in range(1, 100)))
    with open("/dev/null") as devnull:
        return subprocess.run(
            ["rs274", "-g", "-t", str(tools), str(ngc), str(tmp_path / "out.canon")],
            stdin=devnull, capture_output=True, text=True, timeout=300,
        )


@pytest.mark.parametrize("machine", ["hermle-c42", "dmu-65-monoblock", "xyzac-trt"])
@pytest.mark.parametrize("entry", sorted([f"cl/{n}" for n in FIVE_AXIS]
                                         + [f"cl-2/{n}" for n in FIVE_AXIS_2]))
def test_corpus_5axis_files(entry: str, machine: str, tmp_path: Path):
    need_corpus()
    path = _path(entry)
    if not path.is_file():
        pytest.skip(f"{path} not present")
    res = run_cli("run", str(path), "--machine", machine, "-q", "--spindle", "10000",
                  "--tool", "1")
    converted = _check_outcome(res, path)
    if converted and machine == "xyzac-trt" and shutil.which("rs274"):
        check = _rs274(res.stdout, tmp_path)
        assert check.returncode == 0, check.stderr[-2000:]
