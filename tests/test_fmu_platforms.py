"""The standalone FMUs' other platforms: the win64 DLLs (zig) run by a win64 build of the native host
(tests/native/host.c, mingw-w64) under wine, the aarch64-linux libraries (zig) run by an aarch64 build of the
host under qemu-user: the paper loop's and the five-FMU realistic loop's CSVs (and the Dahlquist test model's)
equal the linux64 run's, every sample (win64: to 1e-12 of each column's scale where libm is called); darwin64
(a universal x86_64 + arm64 binary, zig) is checked for the FMI exports in each slice's Mach-O symbol table.
The FMI 3.0 builds the same way: the paper loop with the clocked sliding PD run by tests/native/host3.c built for
x86_64-windows (under wine) and aarch64-linux (under qemu) equals its x86_64-linux run; the x86_64-darwin and
aarch64-darwin binaries export every FMI 3.0 function the standard's header names.
Skipped with the reason where a tool is missing (`make test-setup` installs wine64, mingw-w64, qemu-user-static
and the aarch64 C library with apt-get; zig is the ziglang package).
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
from plan import HERE, compile_host, dahlquist_fmu  # noqa: E402

pytestmark = pytest.mark.slow   # every test cross-compiles for the other platforms (zig) or runs under wine / qemu

WINE = "/usr/lib/wine/wine64"
QEMU = shutil.which("qemu-aarch64-static") or shutil.which("qemu-aarch64")
AARCH64_SYSROOT = "/usr/aarch64-linux-gnu"
MINGW = shutil.which("x86_64-w64-mingw32-gcc")
PLATFORMS = ["linux64", "win64", "aarch64-linux", "darwin64"]
PAPER = ("SubmarinePlant", "SlidingPDController", "PDController", "ReferenceGenerator")
#: the realistic loop's FMUs besides the paper loop's (scenarios/realistic_setpoint.toml, run pd_retuned: the PD
#: controller, which the paper loop's run here does not step)
REALISTIC = ("Thrusters", "Sensors")
#: built for every platform and checked (darwin64 exports, size), run on linux64 only
BUILT_ONLY = ("ApproachPushController",)
#: the FMI 3.0 paper loop: the reference generator, the clocked sliding PD, the plant
PAPER3 = ("SubmarinePlant", "SlidingPDController", "ReferenceGenerator")


def _zig():
    from subcontact.native import zig_available
    why = zig_available()
    if why:
        pytest.skip(f"no zig for the cross-compiled binaries: {why}")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Dahlquist and, where the kernels are in this tree, the paper loop's and the realistic loop's FMUs, for
    every platform."""
    _zig()
    from subcontact.build import FMUS, build_standalone, standalone_status
    out = tmp_path_factory.mktemp("cross")
    paths = {"Dahlquist": dahlquist_fmu(out / "dahlquist", platforms=PLATFORMS)}
    status = standalone_status()
    for d in FMUS:
        if d.model in PAPER + REALISTIC + BUILT_ONLY and status[d.model] is None:
            paths[d.model] = build_standalone(d, out / "paper", platforms=PLATFORMS)
    return paths


def _plans(tmp: Path, fmus: dict, which: str):
    """The linux64 plan of the Dahlquist run, the paper loop or the realistic loop."""
    if which == "dahlquist":
        from test_fmu_native import _plan
        return _plan(tmp, fmus["Dahlquist"])
    missing = [m for m in PAPER + (REALISTIC if which == "realistic loop" else ()) if m not in fmus]
    if missing:
        from subcontact.build import standalone_status
        pytest.skip(f"no standalone build of {', '.join(missing)}: {standalone_status()[missing[0]]}")
    if which == "realistic loop":
        from plan import write_plan

        from test_fmu_standalone_models import _realistic
        scen, instances, con, record, n, _ = _realistic(fmus["SubmarinePlant"].parent, "pd_retuned", 0.02)
        write_plan(tmp / "plan.txt", instances, con, record, scen.start, scen.step, n, tmp / "unzipped",
                   scen.algorithm)
        return tmp / "plan.txt"
    from test_native_host import _plan
    return _plan(tmp, fmus["SubmarinePlant"].parent, stop=0.02, with_pd=False)[0]


def _retarget(plan: Path, platform: str, ext: str, prefix: str = "") -> Path:
    """The plan with each instance's library the one of ``platform``."""
    lines = []
    for ln in plan.read_text().splitlines():
        if ln.startswith("instance "):
            parts = ln.split(" ")
            so = Path(parts[1])
            lib = so.parent.parent / platform / (so.stem + "." + ext)
            assert lib.is_file(), lib
            parts[1] = prefix + str(lib)
            ln = " ".join(parts)
        lines.append(ln)
    out = plan.with_name(f"plan_{platform}.txt")
    out.write_text("\n".join(lines) + "\n")
    return out


def _linux_run(host, plan: Path, tmp: Path) -> np.ndarray:
    r = subprocess.run([str(host), "run", str(plan), str(tmp / "linux64.csv")], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return np.loadtxt(tmp / "linux64.csv", delimiter=",", ndmin=2)


def _need_wine() -> None:
    if not os.path.exists(WINE):
        pytest.skip(f"wine64 is not installed ({WINE}; make test-setup)")
    if not MINGW:
        pytest.skip("mingw-w64 (x86_64-w64-mingw32-gcc) is not installed (make test-setup)")


def _wine_run(host_source: str, plan: Path, platform: str, tmp: Path, libs=()) -> np.ndarray:
    """The plan's run by the win64 build (mingw-w64) of tests/native/HOST_SOURCE under wine, on the DLLs of
    ``platform`` (win64 for FMI 2.0, x86_64-windows for FMI 3.0)."""
    exe = tmp / (Path(host_source).stem + ".exe")
    subprocess.run([MINGW, "-O2", "-std=gnu11", "-D__USE_MINGW_ANSI_STDIO=1", "-o", str(exe), str(HERE / host_source),
                    "-static", *libs], check=True, capture_output=True, text=True)
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(tmp.parent / f"wineprefix-{exe.stem}"))
    r = subprocess.run([WINE, str(exe), "run", "Z:" + str(_retarget(plan, platform, "dll", "Z:")),
                        "Z:" + str(tmp / "win64.csv")], capture_output=True, text=True, timeout=1200, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return np.loadtxt(tmp / "win64.csv", delimiter=",", ndmin=2)


def _libm_close(got: np.ndarray, want: np.ndarray, label: str) -> None:
    """got equals want to 1e-12 of each column's scale (max(1, max |column|)): sin, cos, exp, tanh, atan2 ...
    come from the Windows C runtime under wine, whose last bits may differ from glibc's (the toolchain notes
    saw one product agree; the loops' libm calls do not all agree)."""
    assert got.shape == want.shape
    scale = np.maximum(1.0, np.max(np.abs(want), axis=0))
    rel = float(np.max(np.abs(got - want) / scale))
    print(f"{label}: max |diff| / column scale = {rel:.3g}")
    assert rel <= 1e-12, rel


@pytest.mark.parametrize("which", ["dahlquist", "paper loop", "realistic loop"])
def test_win64_under_wine_equals_linux64(fmus, host, tmp_path, which):
    _need_wine()
    plan = _plans(tmp_path, fmus, which)
    want = _linux_run(host, plan, tmp_path)
    got = _wine_run("host.c", plan, "win64", tmp_path, libs=("-lpthread",))
    if which == "dahlquist":
        assert got.shape == want.shape and np.array_equal(got, want)   # +, -, * only: equal on every IEEE 754 machine
    else:
        _libm_close(got, want, "win64 vs linux64")


@pytest.mark.parametrize("which", ["dahlquist", "paper loop", "realistic loop"])
def test_aarch64_under_qemu_equals_linux64(fmus, host, tmp_path, which):
    if not QEMU:
        pytest.skip("qemu-user-static is not installed (make test-setup)")
    if not os.path.exists(f"{AARCH64_SYSROOT}/lib/ld-linux-aarch64.so.1"):
        pytest.skip(f"the aarch64 C library is not installed ({AARCH64_SYSROOT}: libc6-arm64-cross; make test-setup)")
    plan = _plans(tmp_path, fmus, which)
    want = _linux_run(host, plan, tmp_path)
    exe = tmp_path / "host_aarch64"
    subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", "aarch64-linux-gnu.2.17", "-O2", "-std=gnu11",
                    "-o", str(exe), str(HERE / "host.c"), "-ldl", "-lpthread", "-lm"], check=True, capture_output=True,
                   text=True)
    r = subprocess.run([QEMU, "-L", AARCH64_SYSROOT, str(exe), "run", str(_retarget(plan, "aarch64-linux", "so")),
                        str(tmp_path / "aarch64.csv")], capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    got = np.loadtxt(tmp_path / "aarch64.csv", delimiter=",", ndmin=2)
    assert got.shape == want.shape and np.array_equal(got, want)


def macho_exports(data: bytes) -> dict[str, set[str]]:
    """{architecture: external defined symbols} of a (fat or thin) 64-bit Mach-O file, from LC_SYMTAB."""
    archs = {0x01000007: "x86_64", 0x0100000C: "arm64"}
    slices = []
    if struct.unpack_from(">I", data, 0)[0] == 0xCAFEBABE:
        (n,) = struct.unpack_from(">I", data, 4)
        for k in range(n):
            cpu, _sub, off, size, _al = struct.unpack_from(">IIIII", data, 8 + 20 * k)
            slices.append((archs.get(cpu, hex(cpu)), data[off:off + size]))
    else:
        slices.append((archs.get(struct.unpack_from("<I", data, 4)[0], "?"), data))
    out = {}
    for arch, b in slices:
        magic, _cpu, _sub, _ft, ncmds, _size, _flags, _res = struct.unpack_from("<IIIIIIII", b, 0)
        assert magic == 0xFEEDFACF, hex(magic)
        off, syms = 32, set()
        for _ in range(ncmds):
            cmd, cmdsize = struct.unpack_from("<II", b, off)
            if cmd == 0x2:                                   # LC_SYMTAB
                symoff, nsyms, stroff, _strsize = struct.unpack_from("<IIII", b, off + 8)
                for i in range(nsyms):
                    strx, ntype, _sect, _desc, _value = struct.unpack_from("<IBBHQ", b, symoff + 16 * i)
                    if ntype & 0x01 and (ntype & 0x0E) == 0x0E:   # N_EXT, N_SECT: defined and exported
                        end = b.index(b"\0", stroff + strx)
                        syms.add(b[stroff + strx:end].decode())
            off += cmdsize
        out[arch] = syms
    return out


def test_darwin64_exports_every_fmi_function_in_both_architectures(fmus):
    from subcontact.fmucheck import FMI2_CS_FUNCTIONS
    for model, path in fmus.items():
        with zipfile.ZipFile(path) as z:
            exports = macho_exports(z.read(f"binaries/darwin64/{model}.dylib"))
        assert set(exports) == {"x86_64", "arm64"}, (model, set(exports))
        for arch, syms in exports.items():
            missing = [f for f in FMI2_CS_FUNCTIONS if "_" + f not in syms]
            assert not missing, (model, arch, missing)


def test_every_standalone_fmu_is_at_most_300_kb_with_all_platforms(fmus):
    for model, path in fmus.items():
        assert path.stat().st_size <= 300 * 1024, (model, path.stat().st_size)
        with zipfile.ZipFile(path) as z:
            plats = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
        assert plats == set(PLATFORMS), (model, plats)


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    """The FMI 3.0 paper loop's FMUs with the binaries of every FMI 3.0 platform we build."""
    _zig()
    from subcontact.build_fmi3 import build_all3
    from subcontact.native import FMI3_PLATFORMS
    return build_all3(tmp_path_factory.mktemp("cross3"), models=PAPER3, platforms=tuple(FMI3_PLATFORMS))


def _paper_run3(fmus3, tmp: Path) -> tuple[Path, np.ndarray]:
    """The FMI 3.0 paper loop's plan (20 ms, 400 steps, the controller's clock at every step) and its
    x86_64-linux run by tests/native/host3.c."""
    from fmi3_builds import build_fmi2_standalone, compile_host3, write_plan3

    from test_fmi3_native import _loop
    d2 = build_fmi2_standalone(tmp / "fmi2", PAPER3)["SubmarinePlant"].parent   # the loop is assembled on FMI 2.0
    scen, inst3, con, record, n = _loop((d2, fmus3["SubmarinePlant"].parent), stop=0.02, fmi=3)
    write_plan3(tmp / "plan3.txt", inst3, con, record, scen.start, scen.step, n, tmp / "u3")
    host3 = compile_host3(tmp)
    r = subprocess.run([str(host3), "run", str(tmp / "plan3.txt"), str(tmp / "x86_64-linux.csv")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    want = np.loadtxt(tmp / "x86_64-linux.csv", delimiter=",", ndmin=2)
    assert want.shape == (n + 1, len(record) + 1) and np.ptp(want[:, 1:], axis=0).max() > 1.0   # the loop moved
    return tmp / "plan3.txt", want


def test_fmi3_paper_loop_on_win64_under_wine_equals_x86_64_linux(fmus3, tmp_path):
    _need_wine()
    plan, want = _paper_run3(fmus3, tmp_path)
    _libm_close(_wine_run("host3.c", plan, "x86_64-windows", tmp_path), want, "FMI 3.0 win64 vs x86_64-linux")


def test_fmi3_paper_loop_on_aarch64_under_qemu_equals_x86_64_linux(fmus3, tmp_path):
    if not QEMU:
        pytest.skip("qemu-user-static is not installed (make test-setup)")
    if not os.path.exists(f"{AARCH64_SYSROOT}/lib/ld-linux-aarch64.so.1"):
        pytest.skip(f"the aarch64 C library is not installed ({AARCH64_SYSROOT}: libc6-arm64-cross; make test-setup)")
    plan, want = _paper_run3(fmus3, tmp_path)
    exe = tmp_path / "host3_aarch64"
    subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", "aarch64-linux-gnu.2.17", "-O2", "-std=gnu11",
                    "-o", str(exe), str(HERE / "host3.c"), "-ldl", "-lm"], check=True, capture_output=True, text=True)
    r = subprocess.run([QEMU, "-L", AARCH64_SYSROOT, str(exe), "run", str(_retarget(plan, "aarch64-linux", "so")),
                        str(tmp_path / "aarch64.csv")], capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    got = np.loadtxt(tmp_path / "aarch64.csv", delimiter=",", ndmin=2)
    assert got.shape == want.shape and np.array_equal(got, want)


def _fmi3_function_names() -> list[str]:
    """Every function of the FMI 3.0 API, from the standard's header (fmi3Functions.h's fmi3FullName defines)."""
    import re

    from subcontact.native import HERE as NATIVE_DIR
    text = (NATIVE_DIR / "fmi3Functions.h").read_text()
    return re.findall(r"^#define (fmi3[A-Z]\w*)\s+fmi3FullName\(", text, flags=re.M)


def test_fmi3_darwin_binaries_export_every_fmi3_function(fmus3):
    names = _fmi3_function_names()
    assert len(names) > 60 and "fmi3DoStep" in names and "fmi3SetClock" in names
    for model, path in fmus3.items():
        with zipfile.ZipFile(path) as z:
            for plat, arch in (("x86_64-darwin", "x86_64"), ("aarch64-darwin", "arm64")):
                exports = macho_exports(z.read(f"binaries/{plat}/{model}.dylib"))
                assert set(exports) == {arch}, (model, plat, set(exports))
                missing = [f for f in names if "_" + f not in exports[arch]]
                assert not missing, (model, plat, missing)
