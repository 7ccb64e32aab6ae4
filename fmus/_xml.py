"""modelDescription.xml and sources/buildDescription.xml of an exported FMU."""
from __future__ import annotations

import datetime
from xml.sax.saxutils import quoteattr

from motorblocks.core.units import base_unit
from motorblocks.fmus._layout import Layout, Unknown

#: FMI 3.0 BaseUnit attributes: the SI base units and rad
_BASE_ATTRS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _num(value: float) -> str:
    """A float written so that it reads back exactly (``repr``: the shortest round trip)."""
    return repr(float(value))


def _attrs(**attrs) -> str:
    return " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs.items() if v is not None)


def _unknown(tag: str, u: Unknown) -> str:
    attrs = {"valueReference": u.vr, "dependencies": " ".join(map(str, u.dependencies))}
    if u.kinds is not None:
        attrs["dependenciesKind"] = " ".join(u.kinds)
    return f"    <{tag} {_attrs(**attrs)}/>"


def unit_definitions(lay: Layout) -> list[str]:
    """``<UnitDefinitions>`` with every unit a variable uses (none: no element, as FMI 3.0 requires).

    A unit whose SI base is known gets its ``<BaseUnit>`` (exponents of kg, m,
    s, A, K, mol, cd, rad and a factor; "1" is all exponents 0); a unit of
    unknown base is declared by name alone (FMI 3.0 makes BaseUnit optional)."""
    used = list(dict.fromkeys(v.unit for v in lay.variables if v.unit))
    if not used:
        return []
    lines = ["  <UnitDefinitions>"]
    for name in used:
        base = base_unit(name)
        if base is None:
            lines.append(f"    <Unit {_attrs(name=name)}/>")
            continue
        exps, factor = base
        attrs = {k: exps[k] for k in _BASE_ATTRS if k in exps}
        if factor != 1.0:
            attrs["factor"] = _num(factor)
        base_attrs = _attrs(**attrs)
        lines += [f"    <Unit {_attrs(name=name)}>", f"      <BaseUnit {base_attrs}/>" if base_attrs else "      <BaseUnit/>",
                  "    </Unit>"]
    return lines + ["  </UnitDefinitions>"]


def model_description(lay: Layout, *, model_name: str, identifier: str, token: str, description: str,
                      version: str, start_time: float, stop_time: float, step: float) -> str:
    now = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    head = _attrs(fmiVersion="3.0", modelName=model_name, description=description or None,
                  instantiationToken=token, generationTool=f"motorblocks {version}",
                  generationDateAndTime=now, variableNamingConvention="structured")
    me = _attrs(modelIdentifier=identifier, needsCompletedIntegratorStep="false", canBeInstantiatedOnlyOncePerProcess="false",
                canGetAndSetFMUState="false", canSerializeFMUState="false",
                providesDirectionalDerivatives="true", providesAdjointDerivatives="true")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', f"<fmiModelDescription {head}>",
             f"  <ModelExchange {me}/>", *unit_definitions(lay),
             f"  <DefaultExperiment {_attrs(startTime=_num(start_time), stopTime=_num(stop_time), stepSize=_num(step))}/>",
             "  <ModelVariables>"]
    for v in lay.variables:
        a = _attrs(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality,
                   variability=v.variability, initial=v.initial, unit=v.unit or None,
                   derivative=v.derivative, start=None if v.start is None else _num(v.start))
        lines.append(f"    <Float64 {a}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [_unknown("Output", u) for u in lay.outputs]
    lines += [_unknown("ContinuousStateDerivative", u) for u in lay.derivatives]
    lines += [_unknown("InitialUnknown", u) for u in lay.initial_unknowns]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def build_description(identifier: str, sources: list[str]) -> str:
    files = "\n".join(f"      <SourceFile {_attrs(name=s)}/>" for s in sources)
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f"  <BuildConfiguration {_attrs(modelIdentifier=identifier)}>\n"
            f'    <SourceFileSet language="C99">\n{files}\n    </SourceFileSet>\n'
            f'    <Library name="m"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n')
