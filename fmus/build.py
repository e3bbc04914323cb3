"""Build a native FMI 2.0 (or 3.0, `fmi_version=3`) co-simulation FMU of a control law.

    build_fmu("FxNTSMC", urdf_text, "out/FxNTSMC.fmu", params="paper") -> Path

The steps: the law's CasADi functions for the arm (`controllers.build_law`), the FMU's
variables from them and the parameter dataclass (`fmus.spec`), C from CasADi's code
generator plus our tables and checks (`fmus.codegen`), modelDescription.xml
(`fmus.model_description`), the system C compiler, a deterministic zip written to a
temporary file next to the target and renamed into place: a failed build never leaves a
half-written FMU. Everything up to the compiler is a `StagedFMU` (`stage_fmu`,
`stage_law_fmu`): its `fingerprint` hashes every file that goes into the FMU, the flags and
the compiler, which is the FMU cache's key (`cosim.master.cached_fmu`).

Compiler: $CC, else cc, gcc or clang on PATH, with `CFLAGS` below. -O2 without fast-math
and without FMA contraction keeps the binary bit-identical to CasADi's own evaluation.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from controllers import PARAM_CLASSES, LawParams, build_law, named_params
from controllers.params import ParameterError
from filerules import atomic_output
from fmus.codegen import (
    FMI2_HEADERS,
    GLUE_DIR,
    GLUE_FILES,
    casadi_source,
    law_body,
    write_sources,
)
from fmus.model_description import documentation_html, model_description_xml
from fmus.spec import CODEGEN_VERSION, FMUSpec, make_spec
from plant.robot import GRAVITY_MPS2

CFLAGS = ("-std=c99", "-O2", "-fno-fast-math", "-ffp-contract=off", "-fPIC",
          "-fvisibility=hidden", "-Wall", "-Wextra", "-Wno-unused-parameter")
LDFLAGS = ("-shared", "-Wl,-z,defs")
LIBS = ("-lm",)
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class FMUBuildError(RuntimeError):
    """The FMU could not be built; the message says why in one line (plus compiler output)."""


def find_compiler(cc: str | None = None) -> str:
    """The C compiler to use: `cc`, $CC, or the first of cc, gcc, clang on PATH."""
    candidates = [cc] if cc else ([os.environ["CC"]] if os.environ.get("CC") else
                                  ["cc", "gcc", "clang"])
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    raise FMUBuildError(f"no C compiler found (tried {', '.join(candidates)}); install gcc "
                        f"or set CC")


def binary_platform() -> tuple[str, str]:
    """(FMI 2.0 platform directory, shared-library extension) for this machine."""
    import fmpy

    if fmpy.platform not in ("linux64", "linux32", "darwin64"):
        raise FMUBuildError(
            f"building the binary is supported on Linux and macOS, not {fmpy.platform}; "
            f"build an FMU here and rebuild it there with `fmpy compile`")
    return fmpy.platform, fmpy.sharedLibraryExtension


def glue_fingerprint() -> str:
    """A hash of everything hand-written that goes into an FMU (glue, headers, flags)."""
    from fmus.codegen import FMI3_GLUE, FMI3_HEADERS, fmi2_header_dir

    h = hashlib.sha256(CODEGEN_VERSION.encode())
    hdr = fmi2_header_dir()
    for path in [GLUE_DIR / f for f in GLUE_FILES + (FMI3_GLUE,)] + \
            [hdr / f for f in FMI2_HEADERS + FMI3_HEADERS]:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(" ".join(CFLAGS + LDFLAGS + LIBS).encode())
    return h.hexdigest()


def robot_name_of(urdf_text: str) -> str:
    try:
        return ET.fromstring(urdf_text).get("name") or "robot"
    except ET.ParseError:
        return "robot"


def resolve_params(law: str, params: str | LawParams, n_dof: int) -> LawParams:
    if isinstance(params, str):
        return named_params(law, params, n_dof=n_dof)
    if not isinstance(params, PARAM_CLASSES[law]):
        raise ParameterError(f"{law} takes {PARAM_CLASSES[law].__name__}, got "
                             f"{type(params).__name__}")
    return params


def compile_binary(src_dir: Path, ident: str, out_lib: Path, cc: str | None = None) -> None:
    compiler = find_compiler(cc)
    out_lib.parent.mkdir(parents=True, exist_ok=True)
    # relative source path, run in sources/: no temporary path ends up in the binary
    cmd = [compiler, *CFLAGS, *LDFLAGS, "-I.", "-o", str(out_lib.resolve()), f"{ident}.c",
           *LIBS]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=src_dir)
    if proc.returncode != 0:
        detail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[:20])
        raise FMUBuildError(f"compiling {ident}.c failed ({Path(compiler).name} exit "
                            f"{proc.returncode})" + (f":\n{detail}" if detail else ""))


def guid_from_digest(digest: bytes) -> str:
    """"{...}": a version-8 UUID (RFC 9562, "custom": version 5 would promise SHA-1) of the
    first 122 bits of a SHA-256 digest, the variant bits 10. Python 3.11's `uuid` refuses
    version=8, so the bits are set here. Every FMU's GUID is written by this function."""
    n = int.from_bytes(digest[:16], "big")
    n = (n & ~(0xF << 76)) | (0x8 << 76)        # version 8
    n = (n & ~(0x3 << 62)) | (0x2 << 62)        # the RFC 4122/9562 variant
    return "{" + str(uuid.UUID(int=n)) + "}"


def _guid(*parts: str) -> str:
    """The GUID of a law's or component's FMU from the texts that make it."""
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p.encode("utf-8")).digest())
    return guid_from_digest(h.digest())


def _zip_dir(root: Path, target: Path) -> None:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    files.sort(key=lambda p: p.relative_to(root).as_posix() != "modelDescription.xml")
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            mode = 0o755 if "binaries" in path.relative_to(root).parts else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, path.read_bytes())


def build_spec(law: str, urdf_text: str, params: str | LawParams = "paper", *,
               gravity_mps2: float = GRAVITY_MPS2):
    """(law functions, FMUSpec) without writing anything."""
    functions = build_law(law, urdf_text, gravity_mps2=gravity_mps2)
    p = resolve_params(law, params, functions.n_dof)
    return functions, make_spec(functions, p, robot_name_of(urdf_text))


def build_fmu(law: str, urdf_text: str, out: str | Path, *, params: str | LawParams = "paper",
              gravity_mps2: float = GRAVITY_MPS2, cc: str | None = None,
              fmi_version: int = 2) -> Path:
    """Build `out` (a .fmu file) for `law` on the arm of `urdf_text`; returns its path.

    `params`: a named set ("paper", "equal-gain") or a parameter dataclass instance; its
    values become the parameters' start values. Raises ParameterError / NominalModelError
    for bad input and FMUBuildError when compiling fails; `out` is then untouched.
    fmi_version: 2 (FMI 2.0, scalars q[1] ..) or 3 (FMI 3.0, arrays q with a Dimension).
    """
    _check_version(fmi_version)
    out = Path(out)
    if out.suffix != ".fmu":
        raise FMUBuildError(f"{out}: an FMU file name must end in .fmu")
    with stage_law_fmu(law, urdf_text, params=params, gravity_mps2=gravity_mps2, cc=cc,
                       fmi_version=fmi_version) as staged:
        return staged.write(out)


FMI_VERSIONS = (2, 3)


def _check_version(fmi_version) -> None:
    if fmi_version not in FMI_VERSIONS:
        raise FMUBuildError(f"fmi_version {fmi_version!r}: choose 2 (FMI 2.0) or 3 "
                            f"(FMI 3.0)")


COMPONENTS = ("plant", "reference", "sensor")


def build_component_fmu(component: str, urdf_text: str, out: str | Path, *,
                        cc: str | None = None, fmi_version: int = 2,
                        delay_capacity: int | None = None) -> Path:
    """Build `out` (a .fmu) of the plant, the reference or the sensor for the arm of
    `urdf_text`.

    Raises NominalModelError for a URDF that is not a serial arm, FMUBuildError when
    compiling fails; `out` is then untouched. fmi_version: 2 or 3, as for build_fmu;
    delay_capacity: the sensor's room for delayed torques (fmus.sensor_fmu).
    """
    _check_version(fmi_version)
    out = Path(out)
    if out.suffix != ".fmu":
        raise FMUBuildError(f"{out}: an FMU file name must end in .fmu")
    if component == "sensor":
        from fmus.sensor_fmu import DEFAULT_DELAY_CAPACITY, sensor_component

        spec, body = sensor_component(urdf_text, delay_capacity or DEFAULT_DELAY_CAPACITY)
        return package_fmu(spec, None, body, out, cc=cc, fmi_version=fmi_version,
                           origin="the measurement chain and delay line of fmus/sensor_fmu.py")
    if component == "plant":
        from fmus.plant_fmu import plant_component as make
        origin = "the arm's dynamics (adam) and plant/disturbance.py's friction and torque"
    elif component == "reference":
        from fmus.reference_fmu import reference_component as make
        origin = "the Section 4 reference (circle and closed-form IK, or joint sines)"
    else:
        raise FMUBuildError(f"unknown component {component!r}; choose one of {list(COMPONENTS)}")
    spec, functions, body = make(urdf_text)
    casadi_text = casadi_source(functions, f"{spec.model_identifier}_casadi.c",
                                prefix=f"{spec.model_identifier}_cg_")
    return package_fmu(spec, casadi_text, body, out, origin=origin, cc=cc,
                       fmi_version=fmi_version)


def _describe(spec: FMUSpec, token: str, sources: list[str], fmi_version: int, tool: str,
              version: str) -> str:
    if fmi_version == 3:
        from fmus.fmi3 import model_description3_xml

        return model_description3_xml(spec, token, generation_tool=tool, version=version)
    return model_description_xml(spec, token, sources, generation_tool=tool, version=version)


def package_fmu(spec: FMUSpec, casadi_text: str | None, body: str, out: Path, *, origin: str,
                cc: str | None = None, fmi_version: int = 2) -> Path:
    """Sources, modelDescription.xml, documentation and the compiled binary of `spec`,
    zipped into `out` through a temporary file (a failed build leaves `out` untouched).
    FMI 3.0 (fmi_version 3): the binary under binaries/<platform tuple>/ (x86_64-linux)
    and sources/buildDescription.xml."""
    with stage_fmu(spec, casadi_text, body, origin=origin, cc=cc,
                   fmi_version=fmi_version) as staged:
        return staged.write(out)


class StagedFMU:
    """Every file of one FMU but its binary, in a temporary folder: what a cache key hashes
    (`fingerprint`) and, on a miss, what is compiled and zipped (`write`). A context
    manager; the folder is removed on leaving it."""

    def __init__(self, ident: str, root: Path, lib: Path, compiler: str, tmp) -> None:
        self.ident, self.root, self.lib, self.compiler = ident, root, lib, compiler
        self._tmp = tmp

    def fingerprint(self) -> str:
        """sha256 (hex) of everything the FMU is made of: every staged file (path and
        bytes: the generated C, the glue, the headers, modelDescription.xml, ...), where the
        binary goes, the compile and link flags and the compiler (its path and version)."""
        h = hashlib.sha256()
        for path in sorted(p for p in self.root.rglob("*") if p.is_file()):
            data = path.read_bytes()
            h.update(f"{path.relative_to(self.root).as_posix()}\0{len(data)}\0".encode())
            h.update(data)
        rel = self.lib.relative_to(self.root).as_posix()
        h.update("\0".join((rel, *CFLAGS, *LDFLAGS, *LIBS,
                             compiler_identity(self.compiler))).encode())
        return h.hexdigest()

    def write(self, out: str | Path) -> Path:
        """Compile the binary and zip the FMU into `out` (atomically, honouring the umask)."""
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        compile_binary(self.root / "sources", self.ident, self.lib, self.compiler)
        with atomic_output(out) as part:
            _zip_dir(self.root, part)
        return out

    def close(self) -> None:
        self._tmp.cleanup()

    def __enter__(self) -> StagedFMU:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def stage_fmu(spec: FMUSpec, casadi_text: str | None, body: str, *, origin: str,
              cc: str | None = None, fmi_version: int = 2) -> StagedFMU:
    """The files of `spec`'s FMU but its binary, written into a temporary folder."""
    import fmpy

    plat, ext = binary_platform()
    if fmi_version == 3:
        plat = fmpy.platform_tuple
    compiler = find_compiler(cc)  # fail before any work
    ident = spec.model_identifier
    tool = generation_tool()
    version = _package_version()
    probe = _describe(spec, "{GUID}", [f"{ident}.c"], fmi_version, tool, version)
    guid = _guid(probe, casadi_text or "", body, glue_fingerprint())
    tmp = tempfile.TemporaryDirectory(prefix=f"fxsmc-fmu-{ident}-")
    try:
        root = Path(tmp.name) / "fmu"
        sources = write_sources(spec, guid, casadi_text, body, root / "sources", origin=origin,
                                fmi_version=fmi_version)
        xml = _describe(spec, guid, sources, fmi_version, tool, version)
        if fmi_version == 3:
            from fmus.fmi3 import build_description_xml

            (root / "sources" / "buildDescription.xml").write_text(
                build_description_xml(ident, CFLAGS), encoding="utf-8")
        (root / "modelDescription.xml").write_text(xml, encoding="utf-8")
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(
            documentation_html(spec, guid, fmi_version), encoding="utf-8")
    except BaseException:
        tmp.cleanup()
        raise
    return StagedFMU(ident, root, root / "binaries" / plat / f"{ident}{ext}", compiler, tmp)


def law_origin(law: str) -> str:
    """Where a law's FMU comes from, for its C header: the module whose build() gives its
    functions and its parameter class, as registered (a plug-in's own module, not ours)."""
    cls = PARAM_CLASSES[law]
    return (f"the law's CasADi functions and its parameter dataclass "
            f"({cls.module}.build, {cls.__module__}.{cls.__qualname__})")


def stage_law_fmu(law: str, urdf_text: str, *, params: str | LawParams = "paper",
                  gravity_mps2: float = GRAVITY_MPS2, cc: str | None = None,
                  fmi_version: int = 2) -> StagedFMU:
    """`build_fmu` up to the compiler: the law's FMU staged (see `StagedFMU`)."""
    _check_version(fmi_version)
    functions, spec = build_spec(law, urdf_text, params, gravity_mps2=gravity_mps2)
    casadi_text = casadi_source(functions, f"{spec.model_identifier}_casadi.c")
    origin = law_origin(law)
    return stage_fmu(spec, casadi_text, law_body(spec, functions), origin=origin, cc=cc,
                     fmi_version=fmi_version)


@functools.lru_cache(maxsize=8)
def _compiler_version(path: str, mtime_ns: int, size: int) -> str:
    proc = subprocess.run([path, "--version"], capture_output=True, text=True)
    return proc.stdout.strip() or proc.stderr.strip()


def compiler_identity(compiler: str) -> str:
    """The compiler's resolved path and `--version` text (asked again when the file
    changes): a new compiler is a new cache key."""
    path = os.path.realpath(compiler)
    st = os.stat(path)
    return f"{path}\0{_compiler_version(path, st.st_mtime_ns, st.st_size)}"


def generation_tool() -> str:
    import casadi

    return f"fxsmc.fmus {CODEGEN_VERSION} (CasADi {casadi.__version__})"


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fxsmc")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0"


__all__ = ["CFLAGS", "FMUBuildError", "FMUSpec", "StagedFMU", "build_component_fmu", "build_fmu",
           "build_spec", "compile_binary", "compiler_identity", "find_compiler",
           "glue_fingerprint", "package_fmu", "stage_fmu", "stage_law_fmu"]
