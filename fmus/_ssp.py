"""A co-simulation diagram as an SSP file (System Structure and Parameterization, SSP 1.0).

``SystemStructure.ssd`` holds the system: one component per block, its FMU
under ``resources/``, the diagram's connections, and:

- inputs that nothing drives and that ``[inputs]`` gives no value: inputs of
  the system (``in.block.variable``);
- outputs nothing reads: outputs of the system (``out.block.variable``);
- the ``[inputs]`` constants: connectors of kind ``parameter``, their values
  in the system's ParameterBinding (an inline ``ssv:ParameterSet`` named
  ``inputs``, entries ``block.variable``).  A master applies them before the
  FMUs initialise; fmpy's ``simulate_ssp`` does so when given that set::

      from fmpy.ssp.ssd import read_ssd
      from fmpy.ssp.simulation import simulate_ssp
      ps = read_ssd("x.ssp").system.parameterBindings[0].parameterValues[0]
      simulate_ssp("x.ssp", stop_time=..., step_size=..., parameter_set=ps)

Each distinct FMU file is stored once, however many blocks use it; two
different FMUs of the same file name are stored under different names.
fmpy's SSP simulator takes FMI 1.0 and 2.0 FMUs only (an SSP of FMI 3.0 FMUs
is valid, for other masters).  fmpy's master is Jacobi and starts every
connection at 0: it equals ours where every connected output starts at 0.
"""
from __future__ import annotations

import hashlib
import os
import stat
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from motorblocks.core import limits
from motorblocks.core.errors import MotorblocksError


def check_ssp_path(text: str) -> Path:
    """The SSP file to write at ``text``, refused (MotorblocksError) before anything is run or written:
    a name ending in .ssp, in a directory that is there and writable, not a directory or a special file."""
    why = limits.path_problem(text)
    if why:
        raise MotorblocksError(f"--ssp {limits.shown(text)!r}: cannot be a file: {why}")
    path = Path(text)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise MotorblocksError(f"--ssp {text}: {e.strerror}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise MotorblocksError(f"--ssp {text}: is a directory; expected the SSP file to write, e.g. "
                               f"--ssp {Path(text) / 'system.ssp'}")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise MotorblocksError(f"--ssp {text}: is not a regular file; expected the SSP file to write")
    if path.suffix.lower() != ".ssp":
        raise MotorblocksError(f"--ssp {text}: expected a file name ending in .ssp, e.g. --ssp "
                               f"{path.with_name(path.name + '.ssp')}")
    parent = path.parent
    if not parent.is_dir():
        raise MotorblocksError(f"--ssp {text}: no directory {parent} to write it into")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise MotorblocksError(f"--ssp {text}: the directory {parent} is not writable")
    return path


def _resources(cd) -> dict[str, str]:
    """Block -> the archive member of its FMU: each distinct file once; names made distinct."""
    member_of: dict[str, str] = {}   # content hash -> member
    taken: set[str] = set()
    out = {}
    for n, node in cd.nodes.items():
        digest = hashlib.sha256(node.path.read_bytes()).hexdigest()
        if digest not in member_of:
            stem, suffix = Path(node.path.name).stem, Path(node.path.name).suffix or ".fmu"
            name, k = f"resources/{stem}{suffix}", 2
            while name in taken:
                name, k = f"resources/{stem}-{k}{suffix}", k + 1
            taken.add(name)
            member_of[digest] = name
        out[n] = member_of[digest]
    return out


def _ssd(cd, resources: dict[str, str]) -> str:
    driven = {(lk.dst, cd.nodes[lk.dst].inputs[lk.dst_port][j]) for lk in cd.links for j in lk.dst_index}
    used = {(lk.src, cd.nodes[lk.src].outputs[lk.src_port][i]) for lk in cd.links for i in lk.src_index}
    const = {tuple(k.split(".", 1)): v for k, v in cd.constants.items()}
    free_in = [(n, v) for n, node in cd.nodes.items() for names in node.inputs.values() for v in names
               if (n, v) not in driven and (n, v) not in const]
    free_out = [(n, v) for n, node in cd.nodes.items() for names in node.outputs.values() for v in names
                if (n, v) not in used]

    def real(node, v) -> str:
        return "<ssc:Real/>"

    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
             'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
             'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" '
             f"name={quoteattr(cd.name)}>", f"  <ssd:System name={quoteattr(cd.name)}>", "    <ssd:Connectors>"]
    lines += [f"      <ssd:Connector name={quoteattr(f'in.{n}.{v}')} kind=\"input\">{real(cd.nodes[n], v)}</ssd:Connector>"
              for n, v in free_in]
    lines += [f"      <ssd:Connector name={quoteattr(f'out.{n}.{v}')} kind=\"output\">{real(cd.nodes[n], v)}</ssd:Connector>"
              for n, v in free_out]
    lines += ["    </ssd:Connectors>"]
    if const:
        lines += ["    <ssd:ParameterBindings>", "      <ssd:ParameterBinding>", "        <ssd:ParameterValues>",
                  '          <ssv:ParameterSet version="1.0" name="inputs">', "            <ssv:Parameters>"]
        lines += [f"              <ssv:Parameter name={quoteattr(f'{n}.{v}')}><ssv:Real value=\"{value!r}\"/></ssv:Parameter>"
                  for (n, v), value in const.items()]
        lines += ["            </ssv:Parameters>", "          </ssv:ParameterSet>", "        </ssd:ParameterValues>",
                  "      </ssd:ParameterBinding>", "    </ssd:ParameterBindings>"]
    lines += ["    <ssd:Elements>"]
    for n, node in cd.nodes.items():
        lines.append(f'      <ssd:Component name={quoteattr(n)} type="application/x-fmu-sharedlibrary" '
                     f'source={quoteattr(resources[n])}>')
        lines.append("        <ssd:Connectors>")
        for kind, ports in (("input", node.inputs), ("output", node.outputs)):
            for names in ports.values():
                for v in names:
                    k = "parameter" if (n, v) in const else kind
                    lines.append(f"          <ssd:Connector name={quoteattr(v)} kind=\"{k}\">{real(node, v)}</ssd:Connector>")
        lines += ["        </ssd:Connectors>", "      </ssd:Component>"]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for lk in cd.links:
        src, dst = cd.nodes[lk.src], cd.nodes[lk.dst]
        for i, j in zip(lk.src_index, lk.dst_index):
            lines.append(f"      <ssd:Connection startElement={quoteattr(lk.src)} "
                         f"startConnector={quoteattr(src.outputs[lk.src_port][i])} endElement={quoteattr(lk.dst)} "
                         f"endConnector={quoteattr(dst.inputs[lk.dst_port][j])}/>")
    lines += [f"      <ssd:Connection startConnector={quoteattr(f'in.{n}.{v}')} endElement={quoteattr(n)} "
              f"endConnector={quoteattr(v)}/>" for n, v in free_in]
    lines += [f"      <ssd:Connection startElement={quoteattr(n)} startConnector={quoteattr(v)} "
              f"endConnector={quoteattr(f'out.{n}.{v}')}/>" for n, v in free_out]
    lines += ["    </ssd:Connections>", "  </ssd:System>",
              f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{cd.dt * cd.steps!r}"/>',
              "</ssd:SystemStructureDescription>", ""]
    return "\n".join(lines)


def stage_ssp(cd, path: str | Path) -> Path:
    """The SSP of ``cd`` written whole into a hidden file beside ``path`` (``.NAME.part``), for the
    caller to move into place (``Path.replace``) once everything else is written; nothing is left on failure."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.part")
    try:
        resources = _resources(cd)
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", _ssd(cd, resources))
            written = set()
            for n, node in cd.nodes.items():
                if resources[n] not in written:
                    z.write(node.path, resources[n])
                    written.add(resources[n])
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def write_ssp(cd, path: str | Path) -> Path:
    """The diagram as the SSP file ``path`` (the module docstring says what it holds), whole or not at all."""
    path = Path(path)
    tmp = stage_ssp(cd, path)
    try:
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def ssp_note(cd) -> str | None:
    """What to know about simulating this SSP with fmpy (None: nothing)."""
    v3 = [n for n, node in cd.nodes.items() if node.fmi >= 3]
    if v3:
        return (f"fmpy's SSP simulator (fmpy.ssp) takes FMI 1.0/2.0 FMUs only, and {', '.join(v3)} "
                f"{'is' if len(v3) == 1 else 'are'} FMI 3.0: export with --fmi 2 for it, or use another SSP master")
    return None
