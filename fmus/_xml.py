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


#: the FMU's log categories (mb_core.h's, in its order)
LOG_CATEGORIES = (("logEvents", "instantiation and mode changes"),
                  ("logStatusWarning", "calls that return a warning"),
                  ("logStatusError", "calls that return an error, with the reason (always on)"))

#: the tolerance a variable-step importer is offered (DefaultExperiment)
DEFAULT_TOLERANCE = 1e-6


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _categories() -> list[str]:
    return ["  <LogCategories>", *[f"    <Category {_attrs(name=n, description=d)}/>" for n, d in LOG_CATEGORIES],
            "  </LogCategories>"]


def _experiment(start_time: float, stop_time: float, step: float) -> str:
    attrs = _attrs(startTime=_num(start_time), stopTime=_num(stop_time), tolerance=_num(DEFAULT_TOLERANCE),
                   stepSize=_num(step))
    return f"  <DefaultExperiment {attrs}/>"


def model_description(lay: Layout, *, model_name: str, identifier: str, token: str, description: str,
                      version: str, start_time: float, stop_time: float, step: float, fmi: int = 3,
                      kinds: tuple[str, ...] = ("me",), method: str = "euler", sources: list[str] = ()) -> str:
    """modelDescription.xml of FMI version ``fmi`` (2 or 3) for the interface ``kinds`` ("me", "cs");
    ``step``: the diagram's step, the Co-Simulation's internal step (``method``) and the default one."""
    if fmi == 3:
        return _model_description_3(lay, model_name=model_name, identifier=identifier, token=token,
                                    description=description, version=version, start_time=start_time,
                                    stop_time=stop_time, step=step, kinds=kinds, method=method)
    return _model_description_2(lay, model_name=model_name, identifier=identifier, token=token, description=description,
                                version=version, start_time=start_time, stop_time=stop_time, step=step, kinds=kinds,
                                method=method, sources=sources)


def _model_description_3(lay: Layout, *, model_name, identifier, token, description, version, start_time, stop_time,
                         step, kinds, method) -> str:
    head = _attrs(fmiVersion="3.0", modelName=model_name, description=description or None,
                  instantiationToken=token, generationTool=f"motorblocks {version}",
                  generationDateAndTime=_now(), variableNamingConvention="structured")
    both = dict(canBeInstantiatedOnlyOncePerProcess="false", canGetAndSetFMUState="true", canSerializeFMUState="true",
                providesDirectionalDerivatives="true", providesAdjointDerivatives="true")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', f"<fmiModelDescription {head}>"]
    if "me" in kinds:
        lines.append(f"  <ModelExchange {_attrs(modelIdentifier=identifier, needsCompletedIntegratorStep='false', **both)}/>")
    if "cs" in kinds:
        cs = _attrs(modelIdentifier=identifier, canHandleVariableCommunicationStepSize="true",
                    fixedInternalStepSize=_num(step), hasEventMode="false", canReturnEarlyAfterIntermediateUpdate="false",
                    providesIntermediateUpdate="false", **both)
        lines.append(f"  <CoSimulation {cs}/>")
        lines.append(f"  <!-- Co-Simulation: {method} steps of {step:g} inside each communication step -->")
    lines += [*unit_definitions(lay), *_categories(), _experiment(start_time, stop_time, step), "  <ModelVariables>"]
    for v in lay.variables:
        a = _attrs(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality,
                   variability=v.variability, initial=v.initial, unit=v.unit or None,
                   min=None if v.min is None else _num(v.min), max=None if v.max is None else _num(v.max),
                   derivative=v.derivative, start=None if v.start is None else _num(v.start))
        lines.append(f"    <Float64 {a}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [_unknown("Output", u) for u in lay.outputs]
    lines += [_unknown("ContinuousStateDerivative", u) for u in lay.derivatives]
    lines += [_unknown("InitialUnknown", u) for u in lay.initial_unknowns]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _model_description_2(lay: Layout, *, model_name, identifier, token, description, version, start_time, stop_time,
                         step, kinds, method, sources) -> str:
    """FMI 2.0: ScalarVariables with a Real each; the ModelStructure by 1-based position in ModelVariables."""
    head = _attrs(fmiVersion="2.0", modelName=model_name, guid=token, description=description or None,
                  generationTool=f"motorblocks {version}", generationDateAndTime=_now(),
                  variableNamingConvention="structured", numberOfEventIndicators="0")
    both = dict(needsExecutionTool="false", canBeInstantiatedOnlyOncePerProcess="false",
                canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                providesDirectionalDerivative="true")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', f"<fmiModelDescription {head}>"]
    files = ["    <SourceFiles>", *[f"      <File {_attrs(name=f)}/>" for f in sources], "    </SourceFiles>"] \
        if sources else []

    def element(tag: str, attrs: str) -> list[str]:
        return [f"  <{tag} {attrs}>", *files, f"  </{tag}>"] if files else [f"  <{tag} {attrs}/>"]

    if "me" in kinds:
        lines += element("ModelExchange", _attrs(modelIdentifier=identifier, completedIntegratorStepNotNeeded="true", **both))
    if "cs" in kinds:
        lines += element("CoSimulation", _attrs(modelIdentifier=identifier, canHandleVariableCommunicationStepSize="true",
                                                canInterpolateInputs="false", maxOutputDerivativeOrder="0",
                                                canRunAsynchronuously="false", **both))
        lines.append(f"  <!-- Co-Simulation: {method} steps of {step:g} inside each communication step -->")
    lines += [*unit_definitions(lay), *_categories(), _experiment(start_time, stop_time, step), "  <ModelVariables>"]
    index = {v.vr: k + 1 for k, v in enumerate(lay.variables)}
    for v in lay.variables:
        sv = _attrs(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality,
                    variability=v.variability, initial=v.initial)
        real = _attrs(start=None if v.start is None else _num(v.start), unit=v.unit or None,
                      min=None if v.min is None else _num(v.min), max=None if v.max is None else _num(v.max),
                      derivative=None if v.derivative is None else index[v.derivative])
        lines += [f"    <ScalarVariable {sv}>", f"      <Real {real}/>" if real else "      <Real/>", "    </ScalarVariable>"]
    lines += ["  </ModelVariables>", "  <ModelStructure>"]

    def unknowns(tag: str, items: tuple[Unknown, ...]) -> list[str]:
        if not items:
            return []
        out = [f"    <{tag}>"]
        for u in items:
            attrs = {"index": index[u.vr], "dependencies": " ".join(str(index[d]) for d in u.dependencies)}
            if u.kinds is not None:
                attrs["dependenciesKind"] = " ".join(u.kinds)
            out.append(f"      <Unknown {_attrs(**attrs)}/>")
        return out + [f"    </{tag}>"]

    lines += unknowns("Outputs", lay.outputs) + unknowns("Derivatives", lay.derivatives)
    lines += unknowns("InitialUnknowns", tuple(sorted(lay.initial_unknowns, key=lambda u: index[u.vr])))
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def build_description(identifier: str, sources: list[str]) -> str:
    """sources/buildDescription.xml (FMI 3.0; an FMI 2.0 FMU lists its sources in the model description's
    SourceFiles in its ModelExchange/CoSimulation elements instead)."""
    files = "\n".join(f"      <SourceFile {_attrs(name=s)}/>" for s in sources)
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f"  <BuildConfiguration {_attrs(modelIdentifier=identifier)}>\n"
            f'    <SourceFileSet language="C99">\n{files}\n    </SourceFileSet>\n'
            f'    <Library name="m"/>\n    <Library name="pthread"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n')
