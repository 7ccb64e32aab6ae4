"""An FMU file read without trusting it, and nothing of it run or extracted.

``open_fmu`` is how every part of motorblocks that takes an FMU from a user
opens it (the imported block, the co-simulation master, ``cosim FMU``):

1. the file: a regular file of at most ``limits.MAX_FMU_BYTES``;
2. the archive, from its central directory only: at most
   ``MAX_FMU_FILES`` members, no two of one name, none that would land
   outside the folder it is extracted into, none encrypted or compressed by
   a method Python cannot read, and at most ``MAX_FMU_UNZIPPED`` bytes in all
   as declared (Python's zipfile never writes more than a member declares, so
   this bounds an extraction: a zip bomb is refused before a byte is written);
3. ``modelDescription.xml``: at most ``MAX_FMU_XML_BYTES``, no DTD (so no
   entity expands), at most ``MAX_FMU_VARIABLES`` variables counted in its
   bytes, and only then parsed (fmpy);
4. the model description against the archive: the interface asked for, and
   its binary for this platform; for an FMU exported by motorblocks, every
   Float64 variable against the value-reference table its binary was
   compiled from (``sources/model_config.h``).

``probe_binary`` checks a model description against the binary itself; it
loads and runs the FMU's native code, so only commands that run an FMU call
it (never ``check`` or ``draw``).  Every problem is an ``FmuRefused`` whose
message names what was found and what would do; the caller says where.
"""
from __future__ import annotations

import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from motorblocks.core import limits
from motorblocks.core.errors import MotorblocksError

#: the variable elements of a model description (FMI 1.0/2.0: ScalarVariable; FMI 3.0: one per type)
_VARIABLE = re.compile(rb"<(?:ScalarVariable|Float32|Float64|Int8|UInt8|Int16|UInt16|Int32|UInt32|Int64|UInt64|"
                       rb"Boolean|String|Binary|Enumeration|Clock)\b")
_READABLE = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA}
#: the table of value references that motorblocks compiles into an FMU's binary
_CONFIG = "sources/model_config.h"
_VR_END = re.compile(r"^#define MB_VR_END (\d+)\s*$", re.M)
_NAMES = re.compile(r"MB_NAMES\[\d+\] = \{(.*)\};")
_C_STRING = re.compile(r'"((?:[^"\\]|\\.)*)"')
INTERFACES = {"me": "Model Exchange", "cs": "Co-Simulation"}


class FmuRefused(MotorblocksError):
    """An FMU file that is not read further (the message says why; the caller says where)."""


@dataclass(frozen=True)
class FmuFile:
    """An FMU whose file, archive and model description passed ``open_fmu``."""

    path: Path
    md: object
    #: the archive member of this platform's binary for the interface asked for (None: none asked)
    binary: str | None
    members: frozenset[str]

    @property
    def fmi(self) -> int:
        return int(self.md.fmiVersion.split(".")[0])


def platform_folder(fmi_version: str) -> str:
    """The folder under binaries/ that holds this platform's binaries (FMI 3.0: x86_64-linux; else linux64)."""
    import fmpy

    return fmpy.platform_tuple if fmi_version.startswith("3") else fmpy.platform


def _member_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename
    parts = PurePosixPath(name).parts
    if "\0" in name or "\\" in name or name.startswith("/") or ":" in name or ".." in parts:
        return f"archive member {limits.shown(name)!r} would be extracted outside the FMU's folder"
    if info.flag_bits & 0x1:
        return f"archive member {limits.shown(name)!r} is encrypted"
    if info.compress_type not in _READABLE:
        return f"archive member {limits.shown(name)!r} is compressed by method {info.compress_type}, which cannot be read"
    return None


def _archive(path: Path) -> tuple[zipfile.ZipFile, dict[str, zipfile.ZipInfo]]:
    """The open archive and its members by name, checked (2. above)."""
    try:
        limits.check_file(path, limits.MAX_FMU_BYTES, "FMU file", "MAX_FMU_BYTES")
    except FileNotFoundError:
        raise FmuRefused(f"no FMU file {path}") from None
    except IsADirectoryError:
        raise FmuRefused(f"expected an .fmu file, found the directory {path}") from None
    except limits.LimitError as e:
        raise FmuRefused(f"{path}: {e}") from None
    except OSError as e:
        raise FmuRefused(f"cannot read {limits.shown(str(path))}: {e.strerror or e}") from None
    try:
        zf = zipfile.ZipFile(path)
    except Exception as e:  # noqa: BLE001  (zipfile raises BadZipFile, OSError, ValueError, EOFError, ...)
        raise FmuRefused(f"{path.name} is not an FMU: not a zip archive ({e})") from None
    try:
        infos = zf.infolist()
        if len(infos) > limits.MAX_FMU_FILES:
            raise FmuRefused(f"{path.name}: {limits.over('the number of archive members', len(infos), limits.MAX_FMU_FILES, 'MAX_FMU_FILES')}")
        members: dict[str, zipfile.ZipInfo] = {}
        total = 0
        for info in infos:
            why = _member_problem(info)
            if why:
                raise FmuRefused(f"{path.name}: {why}; nothing was extracted")
            if info.filename in members:
                raise FmuRefused(f"{path.name}: the archive holds two members named {limits.shown(info.filename)!r}")
            members[info.filename] = info
            total += info.file_size
        if total > limits.MAX_FMU_UNZIPPED:
            raise FmuRefused(f"{path.name}: unzipped, its members would be {total:_} bytes, above the limit of "
                             f"{limits.MAX_FMU_UNZIPPED:_} bytes; nothing was extracted; "
                             f"{limits.raise_hint('MAX_FMU_UNZIPPED')}")
    except BaseException:
        zf.close()
        raise
    return zf, members


def _description_bytes(path: Path, zf: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo]) -> bytes:
    """modelDescription.xml's bytes, bounded and counted before anything parses them (3. above)."""
    info = members.get("modelDescription.xml")
    if info is None:
        raise FmuRefused(f"{path.name} is not an FMU: the archive has no modelDescription.xml")
    if info.file_size > limits.MAX_FMU_XML_BYTES:
        raise FmuRefused(f"{path.name}: its modelDescription.xml is {info.file_size:_} bytes, above the limit of "
                         f"{limits.MAX_FMU_XML_BYTES:_} bytes; {limits.raise_hint('MAX_FMU_XML_BYTES')}")
    try:
        raw = zf.read(info)
    except Exception as e:  # noqa: BLE001  (a bad CRC, a truncated member, ...)
        raise FmuRefused(f"{path.name}: its modelDescription.xml cannot be read from the archive ({e})") from None
    if b"<!DOCTYPE" in raw or b"<!ENTITY" in raw:
        raise FmuRefused(f"{path.name}: its modelDescription.xml declares a DTD (<!DOCTYPE> or <!ENTITY>), which no "
                         "FMI model description has; it is not parsed")
    n = len(_VARIABLE.findall(raw))
    if n > limits.MAX_FMU_VARIABLES:
        raise FmuRefused(f"{path.name}: {limits.over('the number of variables its model description declares', n, limits.MAX_FMU_VARIABLES, 'MAX_FMU_VARIABLES')}")
    return raw


def open_fmu(path: str | os.PathLike, interface: str | None = None) -> FmuFile:
    """The FMU at ``path`` read as the module docstring says; ``interface`` ("me", "cs", "any": Model
    Exchange where it has it, else Co-Simulation; or None) is the one it must have, with a binary for
    this platform.  Raises FmuRefused; extracts and loads nothing."""
    from fmpy import read_model_description, sharedLibraryExtension

    path = Path(path)
    zf, members = _archive(path)
    with zf:
        _description_bytes(path, zf, members)
        try:
            md = read_model_description(str(path))
        except Exception as e:  # noqa: BLE001  (fmpy raises bare Exceptions, and IndexError/ValueError on bad indices)
            raise FmuRefused(f"cannot read the model description of {path.name}: {limits.shown(str(e) or type(e).__name__, 300)}") from None
        binary = None
        if interface == "any":  # the interface a simulation of it uses: Model Exchange where there is one
            interface = "me" if md.modelExchange is not None else "cs"
        if interface is not None:
            kind = md.modelExchange if interface == "me" else md.coSimulation
            if kind is None:
                raise FmuRefused(f"{path.name} has no {INTERFACES[interface]} interface")
            ident = kind.modelIdentifier or ""
            if not ident or "/" in ident or "\\" in ident or ident in (".", ".."):
                raise FmuRefused(f"{path.name}: its modelIdentifier {ident!r} cannot name a binary")
            folder = platform_folder(md.fmiVersion)
            binary = f"binaries/{folder}/{ident}{sharedLibraryExtension}"
            if binary not in members:
                others = sorted({m.split("/")[1] for m in members if m.startswith("binaries/") and m.count("/") >= 2})
                has = (f"it has binaries for {', '.join(others)} only" if others else
                       "it has no binaries (build it from its sources for this platform first)")
                raise FmuRefused(f"{path.name} has no binary for this platform ({binary}); {has}")
        if _CONFIG in members and (md.generationTool or "").startswith("motorblocks"):
            _check_table(path, md, zf, members[_CONFIG])
    return FmuFile(path, md, binary, frozenset(members))


def _check_table(path: Path, md, zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """Every Float64 variable of a motorblocks FMU against the value-reference table its binary was
    compiled from: a reference the binary does not have reads as an error there (and as 0 through CasADi)."""
    if info.file_size > limits.MAX_FMU_XML_BYTES:
        return
    try:
        text = zf.read(info).decode("utf-8", "replace")
    except Exception:  # noqa: BLE001  (a damaged source member is no reason to refuse; the binary is checked when run)
        return
    m = _VR_END.search(text)
    if not m:
        return
    end = int(m.group(1))
    names = None
    row = _NAMES.search(text)
    if row:
        names = [re.sub(r"\\(.)", r"\1", s) for s in _C_STRING.findall(row.group(1))]  # fmus/_build.py's _c_strings
    for v in md.modelVariables:
        if v.type not in ("Real", "Float64"):
            continue
        if not 0 <= v.valueReference < end:
            raise FmuRefused(f"{path.name}: its model description declares {v.name} with value reference "
                             f"{v.valueReference}, which its binary does not have (valid: 0..{end - 1}, from "
                             f"{_CONFIG}); it would read as 0")
        if names is not None and len(names) >= end and names[v.valueReference] != v.name:
            raise FmuRefused(f"{path.name}: its model description declares {v.name} with value reference "
                             f"{v.valueReference}, which its binary has as {names[v.valueReference]!r} ({_CONFIG})")


def extract(fmu: FmuFile, target: Path) -> Path:
    """The members of ``fmu`` (checked by ``open_fmu``) extracted into the new directory ``target``;
    on any failure nothing is left of it."""
    import shutil

    target = Path(target)
    target.mkdir(parents=True)
    try:
        with zipfile.ZipFile(fmu.path) as zf:
            for info in zf.infolist():
                if info.filename not in fmu.members:  # the file changed since it was checked
                    raise FmuRefused(f"{fmu.path.name} changed while it was read; try again")
                zf.extract(info, target)
    except FmuRefused:
        shutil.rmtree(target, ignore_errors=True)
        raise
    except Exception as e:  # noqa: BLE001  (a bad CRC, a full disk, ...)
        shutil.rmtree(target, ignore_errors=True)
        raise FmuRefused(f"cannot extract {fmu.path.name}: {getattr(e, 'strerror', None) or e}") from None
    return target


def probe_binary(fmu: FmuFile, unzipped: Path, names: list[str]) -> None:
    """Instantiate the Model Exchange binary of ``fmu`` (unzipped at ``unzipped``) through initialization
    and read the variables ``names``: one the binary does not know is refused with its own message.
    This runs the FMU's native code."""
    from fmpy.fmi2 import FMU2Model
    from fmpy.fmi3 import FMU3Model

    md = fmu.md
    by_name = {v.name: v for v in md.modelVariables}
    vrs = [by_name[n].valueReference for n in names]
    log: list[str] = []
    v3 = md.fmiVersion.startswith("3")
    cls = FMU3Model if v3 else FMU2Model
    model = cls(guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier=md.modelExchange.modelIdentifier,
                instanceName="motorblocks-probe")
    made = False
    try:
        if v3:
            model.instantiate(logMessage=lambda env, status, category, message: log.append(message.decode("utf-8", "replace")))
        else:
            model.instantiate(callbacks=_fmi2_callbacks(log))
        made = True
        if v3:
            model.enterInitializationMode(startTime=0.0)
        else:
            model.setupExperiment(startTime=0.0)
            model.enterInitializationMode()
        get = model.getFloat64 if v3 else model.getReal
        try:
            get(vrs)
        except Exception:  # noqa: BLE001  (fmpy's FMICallException): find which one
            for name, vr in zip(names, vrs):
                try:
                    get([vr])
                except Exception:  # noqa: BLE001
                    said = f" (it says: {log[-1]})" if log else ""
                    raise FmuRefused(f"{fmu.path.name}: its binary cannot read {name} (value reference {vr}), which the "
                                     f"model description declares{said}") from None
            raise
        model.exitInitializationMode()
        model.terminate()
    except FmuRefused:
        raise
    except Exception as e:  # noqa: BLE001
        said = f" (it says: {log[-1]})" if log else ""
        raise FmuRefused(f"{fmu.path.name}: its binary fails to initialise: {e}{said}") from None
    finally:
        _FMI2["log"] = None  # later messages: fmpy's own printer
        if made:
            try:
                model.freeInstance()
            except Exception:  # noqa: BLE001
                pass


#: the FMI 2.0 callbacks of every probe, made once and kept for the process (``_fmi2_callbacks``)
_FMI2: dict = {}


def _fmi2_callbacks(log: list[str]):
    """FMI 2.0 callbacks whose logger keeps the FMU's messages in ``log`` (fmpy formats them) until the next probe.

    fmpy formats an FMI 2.0 message (a C format and its arguments) through a proxy in its logging library, which
    keeps the *last* logger given to ``addLoggerProxy`` in a global and calls it for every FMI 2.0 FMU of the
    process, fmpy's own default ones included.  A logger made per probe would be freed with the probe and leave that
    global dangling: the next FMU to log through fmpy's defaults would call freed memory (seen: an FMI 2.0 FMU that
    refuses a value, after an imported FMU was probed, crashed the process).  So one logger is registered, once, and
    kept: it writes into the log of the probe under way and hands every other message to fmpy's own printer."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE, printLogMessage)

    _FMI2["log"] = log
    if "callbacks" in _FMI2:
        return _FMI2["callbacks"]

    def logger(component, instance, status, category, message):
        sink = _FMI2.get("log")
        if sink is None:
            printLogMessage(component, instance, status, category, message)
        else:
            sink.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:
        from ctypes import byref

        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(cb))
    except Exception:  # noqa: BLE001  (without the proxy the messages are unformatted; they are only shown)
        pass
    _FMI2["callbacks"], _FMI2["logger"] = cb, logger  # kept: fmpy's proxy calls it from now on
    return cb

