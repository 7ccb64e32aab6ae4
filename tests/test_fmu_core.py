"""The FMUs' C core driven directly through ctypes, FMI 2.0 and 3.0: the state machine of each
standard (every exported function in every state: allowed calls are not refused for the state,
the others are errors that name the state), FMU states checked when they are set or deserialized
(finite values inside their bounds, a mode this FMU has, the instance's own interface kind), stale
and foreign FMU state pointers refused without reading the memory (a C driver built with
AddressSanitizer and UBSan at -O2), and Co-Simulation steps it cannot take refused.
"""
from __future__ import annotations

import ctypes as C
import math
import platform
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.fmus._build import fmi_headers, platform_tuple

from test_fmus import DT, P, SYSTEM

OK, ERROR = 0, 3
VERSIONS = (2, 3)

# ---------------------------------------------------------------------------------------------
# A minimal importer: the FMU's shared library through ctypes, every log message kept


LOG3 = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
# fmi2CallbackLogger is variadic; the FMU calls it as (env, name, status, category, "%s", message), and the
# first variadic pointer arrives like a sixth fixed one on the System V (x86_64) and AAPCS64 (aarch64) ABIs
LOG2 = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.c_char_p)


class Callbacks2(C.Structure):
    _fields_ = [("logger", LOG2), ("allocateMemory", C.c_void_p), ("freeMemory", C.c_void_p),
                ("stepFinished", C.c_void_p), ("componentEnvironment", C.c_void_p)]


class Fmu:
    """One unzipped FMU: instances of either kind, its functions by name, what it logged."""

    def __init__(self, unzipped: str, md, fmi: int):
        self.dir, self.md, self.fmi = unzipped, md, fmi
        ident = md.modelExchange.modelIdentifier
        self.so = Path(unzipped) / "binaries" / platform_tuple(fmi) / f"{ident}.so"
        self.lib = C.CDLL(str(self.so))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[str] = []
        if fmi == 3:
            self._log = LOG3(lambda env, status, cat, msg: self.messages.append(msg.decode()))
        else:
            self._log = LOG2(lambda env, name, status, cat, fmt, msg: self.messages.append((msg or fmt).decode()))
            self._callbacks = Callbacks2(self._log, None, None, None, None)

    def __call__(self, name: str, *args) -> int:
        fn = getattr(self.lib, name)
        fn.restype = C.c_int
        return fn(*args)

    def new(self, cs: bool) -> C.c_void_p:
        name, token = b"core", self.md.guid.encode()
        if self.fmi == 3:
            if cs:
                fn = self.lib.fmi3InstantiateCoSimulation
                fn.restype = C.c_void_p
                fn.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool, C.c_bool, C.c_bool, C.c_void_p,
                               C.c_size_t, C.c_void_p, LOG3, C.c_void_p]
                inst = fn(name, token, None, False, True, False, False, None, 0, None, self._log, None)
            else:
                fn = self.lib.fmi3InstantiateModelExchange
                fn.restype = C.c_void_p
                fn.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool, C.c_void_p, LOG3]
                inst = fn(name, token, None, False, True, None, self._log)
        else:
            fn = self.lib.fmi2Instantiate
            fn.restype = C.c_void_p
            fn.argtypes = [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.POINTER(Callbacks2), C.c_int, C.c_int]
            inst = fn(name, 1 if cs else 0, token, None, C.byref(self._callbacks), 0, 1)
        assert inst, self.messages
        return C.c_void_p(inst)

    def free(self, inst) -> None:
        getattr(self.lib, f"fmi{self.fmi}FreeInstance")(inst)

    def f64(self, *values) -> C.Array:
        return (C.c_double * max(1, len(values)))(*values)

    def vrs(self, *names) -> C.Array:
        return (C.c_uint32 * len(names))(*[self.vr[n] for n in names])

    def get(self, inst, *names) -> list[float]:
        out = self.f64(*([0.0] * len(names)))
        fn = "fmi3GetFloat64" if self.fmi == 3 else "fmi2GetReal"
        extra = (C.c_size_t(len(names)),) if self.fmi == 3 else ()
        assert self(fn, inst, self.vrs(*names), C.c_size_t(len(names)), out, *extra) == OK, self.messages
        return list(out)[:len(names)]

    def enter_init(self, inst, t0: float = 0.0) -> int:
        if self.fmi == 3:
            return self("fmi3EnterInitializationMode", inst, C.c_bool(False), C.c_double(0.0), C.c_double(t0),
                        C.c_bool(False), C.c_double(0.0))
        status = self("fmi2SetupExperiment", inst, C.c_int(0), C.c_double(0.0), C.c_double(t0), C.c_int(0),
                      C.c_double(0.0))
        return status or self("fmi2EnterInitializationMode", inst)

    def to_state(self, inst, cs: bool, state: str) -> None:
        """Drive a new instance into ``state`` (a name as the FMU's messages give it)."""
        v = f"fmi{self.fmi}"
        steps = []
        if state != "Instantiated":
            steps.append(lambda: self.enter_init(inst))
        if state not in ("Instantiated", "Initialization Mode"):
            steps.append(lambda: self(f"{v}ExitInitializationMode", inst))
        if state == "Continuous-Time Mode":
            steps.append(lambda: self(f"{v}EnterContinuousTimeMode", inst))
        if state == "Terminated":
            steps.append(lambda: self(f"{v}Terminate", inst))
        for step in steps:
            assert step() == OK, self.messages
        self.messages.clear()


class Built(dict):
    """The test FMU of each FMI version, exported (unchecked: the other test files check it) when first used."""

    def __init__(self, tmp_path_factory):
        super().__init__()
        self.tmp = tmp_path_factory

    def __missing__(self, fmi: int) -> Fmu:
        if platform.system() != "Linux" or platform.machine() not in ("x86_64", "aarch64"):
            pytest.skip("the FMI 2 logger is read as a fixed-argument function (System V or AAPCS64 Linux only)")
        path = self.tmp.mktemp(f"core{fmi}") / "ctrnn.fmu"
        export_fmu(SYSTEM, P, path, dt=DT, steps=20, check=False, options=ExportOptions(fmi=fmi))
        d = extract(str(path), unzipdir=str(self.tmp.mktemp(f"core{fmi}-unzipped")))
        self[fmi] = Fmu(d, read_model_description(d), fmi)
        return self[fmi]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return Built(tmp_path_factory)


# ---------------------------------------------------------------------------------------------
# The state machines.  The states as the FMU names them; I N E C S T below.

STATES = {"I": "Instantiated", "N": "Initialization Mode", "E": "Event Mode", "C": "Continuous-Time Mode",
          "S": "Step Mode", "T": "Terminated"}
ME_STATES, CS_STATES = "INECT", "INST"
ALL = ("INECT", "INST")


def _b():
    return C.byref(C.c_bool())


def _state_then(h, inst, then):
    """An FMU state of ``inst`` (taken in its current state), handed to ``then``; freed afterwards."""
    st = C.c_void_p()
    v = f"fmi{h.fmi}"
    assert h(f"{v}GetFMU{'S' if h.fmi == 3 else 's'}tate", inst, C.byref(st)) == OK, h.messages
    h.messages.clear()
    try:
        return then(st)
    finally:
        h(f"{v}FreeFMU{'S' if h.fmi == 3 else 's'}tate", inst, C.byref(st))


def _serialized(h, inst, st):
    v, s = f"fmi{h.fmi}", "S" if h.fmi == 3 else "s"
    size = C.c_size_t()
    assert h(f"{v}SerializedFMU{s}tateSize", inst, st, C.byref(size)) == OK
    buf = (C.c_char * size.value)()
    assert h(f"{v}SerializeFMU{s}tate", inst, st, buf, size) == OK
    return buf, size


def _deserialize(h, inst, st):
    buf, size = _serialized(h, inst, st)
    h.messages.clear()
    out = C.c_void_p()
    v, s = f"fmi{h.fmi}", "S" if h.fmi == 3 else "s"
    status = h(f"{v}De{'s' if h.fmi == 3 else 'S'}erializeFMU{s}tate", inst, buf, size, C.byref(out))
    h(f"{v}FreeFMU{s}tate", inst, C.byref(out))
    return status


def _x3(h):
    return h.f64(0.0, 0.0, 0.0)


def fmi3_table():
    """Each function the FMI 3.0 FMU exports (but fmi3GetVersion, instantiation and fmi3FreeInstance), a
    call with valid arguments, and the states it is allowed in for Model Exchange and Co-Simulation: the
    "Allowed Function Calls" of each state of the FMI 3.0 standard (2.3 common states, 3.2 Continuous-Time
    Mode, 4.2 Step Mode).  This FMU's Co-Simulation has no Event Mode (hasEventMode false)."""
    t = {
        "SetDebugLogging": (lambda h, i: h("fmi3SetDebugLogging", i, C.c_bool(True), C.c_size_t(0), None), *ALL),
        "Reset": (lambda h, i: h("fmi3Reset", i), *ALL),
        "EnterInitializationMode": (lambda h, i: h.enter_init(i), "I", "I"),
        "ExitInitializationMode": (lambda h, i: h("fmi3ExitInitializationMode", i), "N", "N"),
        "EnterEventMode": (lambda h, i: h("fmi3EnterEventMode", i), "C", ""),
        "Terminate": (lambda h, i: h("fmi3Terminate", i), "EC", "S"),  # the Initialized super state
        "EvaluateDiscreteStates": (lambda h, i: h("fmi3EvaluateDiscreteStates", i), "E", ""),
        "UpdateDiscreteStates": (lambda h, i: h("fmi3UpdateDiscreteStates", i, _b(), _b(), _b(), _b(), _b(),
                                                C.byref(C.c_double())), "E", ""),
        "EnterContinuousTimeMode": (lambda h, i: h("fmi3EnterContinuousTimeMode", i), "E", ""),
        "CompletedIntegratorStep": (lambda h, i: h("fmi3CompletedIntegratorStep", i, C.c_bool(True), _b(), _b()),
                                    "C", ""),
        "SetTime": (lambda h, i: h("fmi3SetTime", i, C.c_double(0.0)), "C", ""),
        "SetContinuousStates": (lambda h, i: h("fmi3SetContinuousStates", i, h.f64(0.1, 0.2, 0.3), C.c_size_t(3)),
                                "C", ""),
        "GetContinuousStates": (lambda h, i: h("fmi3GetContinuousStates", i, _x3(h), C.c_size_t(3)), "NECT", ""),
        "GetContinuousStateDerivatives": (lambda h, i: h("fmi3GetContinuousStateDerivatives", i, _x3(h),
                                                         C.c_size_t(3)), "NECT", ""),
        "GetEventIndicators": (lambda h, i: h("fmi3GetEventIndicators", i, None, C.c_size_t(0)), "NECT", ""),
        "GetNominalsOfContinuousStates": (lambda h, i: h("fmi3GetNominalsOfContinuousStates", i, _x3(h),
                                                         C.c_size_t(3)), "NECT", ""),
        "GetNumberOfEventIndicators": (lambda h, i: h("fmi3GetNumberOfEventIndicators", i,
                                                      C.byref(C.c_size_t())), "IE", ""),
        "GetNumberOfContinuousStates": (lambda h, i: h("fmi3GetNumberOfContinuousStates", i,
                                                       C.byref(C.c_size_t())), "IE", ""),
        "EnterStepMode": (lambda h, i: h("fmi3EnterStepMode", i), "", ""),  # leaves Event Mode
        "DoStep": (lambda h, i: h("fmi3DoStep", i, C.c_double(0.0), C.c_double(DT), C.c_bool(True), _b(), _b(), _b(),
                                  C.byref(C.c_double())), "", "S"),
        "GetOutputDerivatives": (lambda h, i: h("fmi3GetOutputDerivatives", i, h.vrs("y1"), C.c_size_t(1),
                                                (C.c_int32 * 1)(1), h.f64(0.0), C.c_size_t(1)), "", "ST"),
        "ActivateModelPartition": (lambda h, i: h("fmi3ActivateModelPartition", i, C.c_uint32(0), C.c_double(0.0)),
                                   "", ""),
        "GetFloat64": (lambda h, i: h("fmi3GetFloat64", i, h.vrs("net.T[0]"), C.c_size_t(1), h.f64(0.0),
                                      C.c_size_t(1)), *ALL),
        "SetFloat64": (lambda h, i: h("fmi3SetFloat64", i, h.vrs("I"), C.c_size_t(1), h.f64(0.3), C.c_size_t(1)),
                       "INEC", "INS"),
        "GetDirectionalDerivative": (lambda h, i: h("fmi3GetDirectionalDerivative", i, h.vrs("der(net.x[0])"),
                                                    C.c_size_t(1), h.vrs("net.x[0]"), C.c_size_t(1), h.f64(1.0),
                                                    C.c_size_t(1), h.f64(0.0), C.c_size_t(1)), "NECT", "NST"),
        "GetAdjointDerivative": (lambda h, i: h("fmi3GetAdjointDerivative", i, h.vrs("der(net.x[0])"),
                                                C.c_size_t(1), h.vrs("net.x[0]"), C.c_size_t(1), h.f64(1.0),
                                                C.c_size_t(1), h.f64(0.0), C.c_size_t(1)), "NECT", "NST"),
        # super state FMU State Settable: every state
        "GetFMUState": (lambda h, i: _state_then(h, i, lambda st: OK), *ALL),
        "SetFMUState": (lambda h, i: _state_then(h, i, lambda st: h("fmi3SetFMUState", i, st)), *ALL),
        "FreeFMUState": (lambda h, i: h("fmi3FreeFMUState", i, C.byref(C.c_void_p())), *ALL),
        "SerializedFMUStateSize": (lambda h, i: _state_then(h, i, lambda st: h("fmi3SerializedFMUStateSize", i, st,
                                                                               C.byref(C.c_size_t()))), *ALL),
        "SerializeFMUState": (lambda h, i: _state_then(h, i, lambda st: _serialized(h, i, st) and OK), *ALL),
        "DeserializeFMUState": (lambda h, i: _state_then(h, i, lambda st: _deserialize(h, i, st)), *ALL),
        "GetClock": (lambda h, i: h("fmi3GetClock", i, None, C.c_size_t(0), None), "E", ""),
        "SetClock": (lambda h, i: h("fmi3SetClock", i, None, C.c_size_t(0), None), "E", ""),
        # (not supported by this FMU: an error, but not one of the state)
        "GetNumberOfVariableDependencies": (lambda h, i: h("fmi3GetNumberOfVariableDependencies", i, C.c_uint32(1),
                                                           C.byref(C.c_size_t())), *ALL),
        "GetVariableDependencies": (lambda h, i: h("fmi3GetVariableDependencies", i, C.c_uint32(1), None, None, None,
                                                   None, C.c_size_t(0)), *ALL),
        "EnterConfigurationMode": (lambda h, i: h("fmi3EnterConfigurationMode", i), "IE", "IS"),
        "ExitConfigurationMode": (lambda h, i: h("fmi3ExitConfigurationMode", i), "", ""),
        "GetIntervalDecimal": (lambda h, i: h("fmi3GetIntervalDecimal", i, None, C.c_size_t(0), None, None), "NE",
                               "N"),
        "GetIntervalFraction": (lambda h, i: h("fmi3GetIntervalFraction", i, None, C.c_size_t(0), None, None, None),
                                "NE", "N"),
        "GetShiftDecimal": (lambda h, i: h("fmi3GetShiftDecimal", i, None, C.c_size_t(0), None), "N", "N"),
        "GetShiftFraction": (lambda h, i: h("fmi3GetShiftFraction", i, None, C.c_size_t(0), None, None), "N", "N"),
        "SetIntervalDecimal": (lambda h, i: h("fmi3SetIntervalDecimal", i, None, C.c_size_t(0), None), "N", "N"),
        "SetIntervalFraction": (lambda h, i: h("fmi3SetIntervalFraction", i, None, C.c_size_t(0), None, None), "N",
                                "N"),
        "SetShiftDecimal": (lambda h, i: h("fmi3SetShiftDecimal", i, None, C.c_size_t(0), None), "N", "N"),
        "SetShiftFraction": (lambda h, i: h("fmi3SetShiftFraction", i, None, C.c_size_t(0), None, None), "N", "N"),
    }
    for T in ("Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Boolean", "String",
              "Binary"):
        sizes = (None,) if T == "Binary" else ()
        t[f"Get{T}"] = (lambda h, i, T=T, sizes=sizes: h(f"fmi3Get{T}", i, None, C.c_size_t(0), *sizes, None,
                                                          C.c_size_t(0)), *ALL)
        t[f"Set{T}"] = (lambda h, i, T=T, sizes=sizes: h(f"fmi3Set{T}", i, None, C.c_size_t(0), *sizes, None,
                                                          C.c_size_t(0)), "INEC", "INS")
    return {f"fmi3{k}": v for k, v in t.items()}


def fmi2_table():
    """The same for FMI 2.0: its tables of allowed calls (3.2.3 Model Exchange, 4.2.4 Co-Simulation), the
    Co-Simulation state stepComplete as S (fmi2DoStep never returns fmi2Pending: no stepInProgress)."""
    def status(kind, ctype):
        return lambda h, i: h(f"fmi2Get{kind}Status", i, C.c_int(2 if kind == "Real" else 3 if kind == "Boolean"
                                                                 else 0), C.byref(ctype()))

    class EventInfo(C.Structure):
        _fields_ = [("a", C.c_int), ("b", C.c_int), ("c", C.c_int), ("d", C.c_int), ("e", C.c_int),
                    ("t", C.c_double)]

    get, set_ = ("NECT", "NST"), ("INEC", "INS")
    t = {
        "SetDebugLogging": (lambda h, i: h("fmi2SetDebugLogging", i, C.c_int(1), C.c_size_t(0), None), *ALL),
        "Reset": (lambda h, i: h("fmi2Reset", i), *ALL),
        "SetupExperiment": (lambda h, i: h("fmi2SetupExperiment", i, C.c_int(0), C.c_double(0.0), C.c_double(0.0),
                                           C.c_int(0), C.c_double(0.0)), "I", "I"),
        "EnterInitializationMode": (lambda h, i: h("fmi2EnterInitializationMode", i), "I", "I"),
        "ExitInitializationMode": (lambda h, i: h("fmi2ExitInitializationMode", i), "N", "N"),
        "Terminate": (lambda h, i: h("fmi2Terminate", i), "EC", "S"),
        "GetReal": (lambda h, i: h("fmi2GetReal", i, h.vrs("net.T[0]"), C.c_size_t(1), h.f64(0.0)), *get),
        "SetReal": (lambda h, i: h("fmi2SetReal", i, h.vrs("I"), C.c_size_t(1), h.f64(0.3)), *set_),
        "GetDirectionalDerivative": (lambda h, i: h("fmi2GetDirectionalDerivative", i, h.vrs("der(net.x[0])"),
                                                    C.c_size_t(1), h.vrs("net.x[0]"), C.c_size_t(1), h.f64(1.0),
                                                    h.f64(0.0)), *get),
        "GetFMUstate": (lambda h, i: _state_then(h, i, lambda st: OK), *ALL),
        "SetFMUstate": (lambda h, i: _state_then(h, i, lambda st: h("fmi2SetFMUstate", i, st)), *ALL),
        "FreeFMUstate": (lambda h, i: h("fmi2FreeFMUstate", i, C.byref(C.c_void_p())), *ALL),
        "SerializedFMUstateSize": (lambda h, i: _state_then(h, i, lambda st: h("fmi2SerializedFMUstateSize", i, st,
                                                                               C.byref(C.c_size_t()))), *ALL),
        "SerializeFMUstate": (lambda h, i: _state_then(h, i, lambda st: _serialized(h, i, st) and OK), *ALL),
        "DeSerializeFMUstate": (lambda h, i: _state_then(h, i, lambda st: _deserialize(h, i, st)), *ALL),
        "EnterEventMode": (lambda h, i: h("fmi2EnterEventMode", i), "EC", ""),
        "NewDiscreteStates": (lambda h, i: h("fmi2NewDiscreteStates", i, C.byref(EventInfo())), "E", ""),
        "EnterContinuousTimeMode": (lambda h, i: h("fmi2EnterContinuousTimeMode", i), "E", ""),
        "CompletedIntegratorStep": (lambda h, i: h("fmi2CompletedIntegratorStep", i, C.c_int(1),
                                                   C.byref(C.c_int()), C.byref(C.c_int())), "C", ""),
        "SetTime": (lambda h, i: h("fmi2SetTime", i, C.c_double(0.0)), "C", ""),  # (8: pure discrete-time only)
        "SetContinuousStates": (lambda h, i: h("fmi2SetContinuousStates", i, h.f64(0.1, 0.2, 0.3), C.c_size_t(3)),
                                "C", ""),
        "GetEventIndicators": (lambda h, i: h("fmi2GetEventIndicators", i, None, C.c_size_t(0)), "NECT", ""),
        "GetContinuousStates": (lambda h, i: h("fmi2GetContinuousStates", i, _x3(h), C.c_size_t(3)), "NECT", ""),
        "GetDerivatives": (lambda h, i: h("fmi2GetDerivatives", i, _x3(h), C.c_size_t(3)), "NECT", ""),
        "GetNominalsOfContinuousStates": (lambda h, i: h("fmi2GetNominalsOfContinuousStates", i, _x3(h),
                                                         C.c_size_t(3)), "INECT", ""),
        "SetRealInputDerivatives": (lambda h, i: h("fmi2SetRealInputDerivatives", i, h.vrs("I"), C.c_size_t(1),
                                                   (C.c_int * 1)(1), h.f64(0.0)), "", "INS"),
        "GetRealOutputDerivatives": (lambda h, i: h("fmi2GetRealOutputDerivatives", i, h.vrs("y1"), C.c_size_t(1),
                                                    (C.c_int * 1)(1), h.f64(0.0)), "", "ST"),
        "DoStep": (lambda h, i: h("fmi2DoStep", i, C.c_double(0.0), C.c_double(DT), C.c_int(1)), "", "S"),
        "CancelStep": (lambda h, i: h("fmi2CancelStep", i), "", ""),  # stepInProgress only
        "GetStatus": (status("", C.c_int), "", "ST"),
        "GetRealStatus": (status("Real", C.c_double), "", "ST"),
        "GetIntegerStatus": (status("Integer", C.c_int), "", "ST"),
        "GetBooleanStatus": (status("Boolean", C.c_int), "", "ST"),
        "GetStringStatus": (status("String", C.c_char_p), "", "ST"),
    }
    for T in ("Integer", "Boolean", "String"):
        t[f"Get{T}"] = (lambda h, i, T=T: h(f"fmi2Get{T}", i, None, C.c_size_t(0), None), *get)
        t[f"Set{T}"] = (lambda h, i, T=T: h(f"fmi2Set{T}", i, None, C.c_size_t(0), None), "INE", "INS")
    return {f"fmi2{k}": v for k, v in t.items()}


TABLES = {2: fmi2_table(), 3: fmi3_table()}
CASES = [pytest.param(fmi, name, cs, st, id=f"fmi{fmi}-{'cs' if cs else 'me'}-{name}-{st}")
         for fmi in VERSIONS for name in TABLES[fmi] for cs in (False, True)
         for st in (CS_STATES if cs else ME_STATES)]


def _state_name(fmi: int, code: str) -> str:
    return "stepComplete" if (fmi, code) == (2, "S") else STATES[code]


@pytest.mark.parametrize("fmi, name, cs, state", CASES)
def test_each_function_in_each_state_follows_the_standards_state_machine(built, fmi, name, cs, state):
    fmu = built[fmi]
    call, me_allowed, cs_allowed = TABLES[fmi][name]
    allowed = state in (cs_allowed if cs else me_allowed)
    inst = fmu.new(cs)
    try:
        fmu.to_state(inst, cs, STATES[state])
        status = call(fmu, inst)
        said = " | ".join(fmu.messages)
        refused_for_state = f"{name}: not allowed in {_state_name(fmi, state)}"
        if allowed:
            assert status != ERROR or "not allowed in" not in said, said
        else:
            assert status == ERROR and refused_for_state in said, (status, said)
    finally:
        fmu.free(inst)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_the_tables_cover_every_function_the_fmu_exports(built, fmi):
    fmu = built[fmi]
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm to list the library's symbols")
    out = subprocess.run([nm, "-D", "--defined-only", str(fmu.so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.split() and line.split()[-1].startswith("fmi")}
    v = f"fmi{fmu.fmi}"
    lifecycle = {f"{v}GetVersion", f"{v}FreeInstance", "fmi2GetTypesPlatform", "fmi2Instantiate",
                 "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation", "fmi3InstantiateScheduledExecution"}
    assert exported - lifecycle == set(TABLES[fmu.fmi])


# ---------------------------------------------------------------------------------------------
# FMU states given to the FMU are checked as the values set are

#: the head of the FMU's MbState (magic, number of values, mode, interface kind), then one double per value
#: reference; also the layout of the serialized bytes, before the instantiation token
HEAD = struct.Struct("=IIii")


_STATE_FN = {2: {"Get": "fmi2GetFMUstate", "Set": "fmi2SetFMUstate", "Free": "fmi2FreeFMUstate",
                 "Deserialize": "fmi2DeSerializeFMUstate"},
             3: {"Get": "fmi3GetFMUState", "Set": "fmi3SetFMUState", "Free": "fmi3FreeFMUState",
                 "Deserialize": "fmi3DeserializeFMUState"}}


def _sfn(fmu: Fmu, what: str) -> str:
    """An FMU-state function's name in this version (FMI 2.0 spells them FMUstate, DeSerialize)."""
    return _STATE_FN[fmu.fmi][what]


def _take(fmu: Fmu, inst) -> C.c_void_p:
    st = C.c_void_p()
    assert fmu(_sfn(fmu, "Get"), inst, C.byref(st)) == OK, fmu.messages
    return st


def _the_error(fmu: Fmu, status: int, says: str) -> None:
    assert status == ERROR, fmu.messages
    assert len(fmu.messages) == 1 and says in fmu.messages[0], (says, fmu.messages)
    fmu.messages.clear()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_deserialized_state_is_checked_like_the_values_set(built, fmi):
    """NaN values, a parameter outside its bounds, a mode this FMU has not, the other interface kind:
    each one logged message and an error, and no state made."""
    fmu = built[fmi]
    me, cs = fmu.new(False), fmu.new(True)
    try:
        fmu.to_state(me, False, "Event Mode")
        fmu.to_state(cs, True, "Step Mode")
        buf, size = _serialized(fmu, me, _take(fmu, me))
        raw = bytes(buf)

        def tampered(vr=None, value=None, mode=None, kind=None) -> bytes:
            b = bytearray(raw)
            magic, n, m, k = HEAD.unpack_from(b)
            HEAD.pack_into(b, 0, magic, n, m if mode is None else mode, k if kind is None else kind)
            if vr is not None:
                struct.pack_into("=d", b, HEAD.size + 8 * vr, value)
            return bytes(b)

        def deserialize(inst, data: bytes) -> tuple[int, C.c_void_p]:
            out = C.c_void_p()
            fmu.messages.clear()
            return fmu(_sfn(fmu, "Deserialize"), inst, (C.c_char * len(data)).from_buffer_copy(data), size,
                       C.byref(out)), out

        vr = fmu.vr
        for change, says in (
                (dict(vr=vr["net.x[1]"], value=math.nan), "the state's state net.x[1] is nan; expected a finite number"),
                (dict(vr=vr["net.T[0]"], value=0.05), "the state's parameter net.T[0] is 0.050000000000000003, "
                                                      "outside its range [0.1, inf]"),
                (dict(vr=vr["I"], value=-math.inf), "the state's input I is -inf"),
                (dict(vr=0, value=math.nan), "the state's time is nan"),
                (dict(mode=64), "the state's mode 64 is none of the modes of this FMU's Model Exchange"),
                (dict(mode=2 | 4), "the state's mode 6 is none"),
                (dict(mode=16), "the state's mode 16 is none"),  # Step Mode: Co-Simulation's
                (dict(kind=1), "the state is of a Co-Simulation instance, and this instance is Model Exchange"),
                (dict(kind=7), "the state's interface kind 7 is neither")):
            status, out = deserialize(me, tampered(**change))
            _the_error(fmu, status, says)
            assert not out.value
        # the bytes as they were: a state, set without complaint
        status, out = deserialize(me, raw)
        assert status == OK and out.value and fmu(_sfn(fmu, "Set"), me, out) == OK, fmu.messages
        # a Model Exchange state into a Co-Simulation instance, and back
        status, _ = deserialize(cs, raw)
        _the_error(fmu, status, "the state is of a Model Exchange instance, and this instance is Co-Simulation")
        cs_buf, _ = _serialized(fmu, cs, _take(fmu, cs))
        status, _ = deserialize(me, bytes(cs_buf))
        _the_error(fmu, status, "the state is of a Co-Simulation instance, and this instance is Model Exchange")
    finally:
        fmu.free(me)
        fmu.free(cs)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_state_set_is_checked_and_a_refused_one_changes_nothing(built, fmi):
    """SetFMUState checks the state it is given as DeserializeFMUState does (here a state corrupted in
    memory, as a stray write would), and the instance keeps its values when it refuses."""
    fmu = built[fmi]
    me, cs = fmu.new(False), fmu.new(True)
    try:
        fmu.to_state(me, False, "Continuous-Time Mode")
        fmu.to_state(cs, True, "Step Mode")
        st_me, st_cs = _take(fmu, me), _take(fmu, cs)
        _the_error(fmu, fmu(_sfn(fmu, "Set"), cs, st_me), "is of a Model Exchange instance, and this instance is "
                                                          "Co-Simulation")
        _the_error(fmu, fmu(_sfn(fmu, "Set"), me, st_cs), "is of a Co-Simulation instance, and this instance is "
                                                          "Model Exchange")
        names = ["net.x[0]", "net.T[0]", "I"]
        before = fmu.get(me, *names)

        def value(name):
            return C.c_double.from_address(st_me.value + HEAD.size + 8 * fmu.vr[name])

        for name, bad, says in (("net.x[0]", math.nan, "state net.x[0] is nan"),
                                ("net.T[0]", 0.0, "parameter net.T[0] is 0, outside its range [0.1, inf]"),
                                ("I", math.inf, "input I is inf")):
            good = value(name).value
            value(name).value = bad
            _the_error(fmu, fmu(_sfn(fmu, "Set"), me, st_me), says)
            value(name).value = good
        mode = C.c_int.from_address(st_me.value + 8)
        good, mode.value = mode.value, 5
        _the_error(fmu, fmu(_sfn(fmu, "Set"), me, st_me), "the state's mode 5 is none")
        mode.value = good
        assert fmu.get(me, *names) == before
        assert fmu(_sfn(fmu, "Set"), me, st_me) == OK, fmu.messages
    finally:
        fmu.free(me)
        fmu.free(cs)


# ---------------------------------------------------------------------------------------------
# Stale and foreign FMU state pointers: refused without reading freed memory, under AddressSanitizer

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    fprintf(stderr, "[status %d] %s\n", (int)status, message);
}

#define EXPECT(call, want)                                                                               \
    do {                                                                                                 \
        fmi3Status got_ = (call);                                                                        \
        if (got_ != (want)) {                                                                            \
            printf("line %d: %s returned %d, expected %d\n", __LINE__, #call, (int)got_, (int)(want));   \
            return 1;                                                                                    \
        }                                                                                                \
    } while (0)

int main(void) {
    fmi3Instance me, other, cs;
    fmi3FMUState st = NULL, stale = NULL, orphan = NULL, spare = NULL;
    fmi3Boolean a, b, c;
    fmi3Float64 last;
    fmi3Byte bytes[64];
    size_t size = 0;
    char *junk = (char *)malloc(1);
    me = fmi3InstantiateModelExchange("me", TOKEN, NULL, fmi3False, fmi3False, NULL, logger);
    if (!me || !junk) return 2;

    /* a state freed, its pointer kept: refused by every function that takes a state */
    EXPECT(fmi3GetFMUState(me, &st), fmi3OK);
    stale = st;
    EXPECT(fmi3FreeFMUState(me, &st), fmi3OK);
    EXPECT(fmi3SetFMUState(me, stale), fmi3Error);
    EXPECT(fmi3SerializedFMUStateSize(me, stale, &size), fmi3Error);
    EXPECT(fmi3SerializeFMUState(me, stale, bytes, sizeof bytes), fmi3Error);
    EXPECT(fmi3GetFMUState(me, &stale), fmi3Error);  /* overwrite it */
    EXPECT(fmi3FreeFMUState(me, &stale), fmi3Error); /* free it again */

    /* a pointer that never was a state (one byte: reading a header from it would overflow) */
    EXPECT(fmi3SetFMUState(me, (fmi3FMUState)junk), fmi3Error);
    EXPECT(fmi3SerializeFMUState(me, (fmi3FMUState)junk, bytes, sizeof bytes), fmi3Error);

    /* a state of an instance since freed: freed with it, then refused */
    other = fmi3InstantiateModelExchange("other", TOKEN, NULL, fmi3False, fmi3False, NULL, logger);
    if (!other) return 2;
    EXPECT(fmi3GetFMUState(other, &orphan), fmi3OK);
    fmi3FreeInstance(other);
    EXPECT(fmi3SetFMUState(me, orphan), fmi3Error);

    /* a communication step too long to count: refused (no overflowing conversion), time left as it was */
    cs = fmi3InstantiateCoSimulation("cs", TOKEN, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                                     logger, NULL);
    if (!cs) return 2;
    EXPECT(fmi3EnterInitializationMode(cs, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    EXPECT(fmi3ExitInitializationMode(cs), fmi3OK);
    EXPECT(fmi3DoStep(cs, 0.0, 1e20, fmi3True, &a, &b, &c, &last), fmi3Error);
    EXPECT(fmi3DoStep(cs, 0.0, 1e12, fmi3True, &a, &b, &c, &last), fmi3Error);
    EXPECT(fmi3DoStep(cs, 0.0, 0.05, fmi3True, &a, &b, &c, &last), fmi3OK);

    /* states left live are freed with their instance (LeakSanitizer reports them otherwise) */
    EXPECT(fmi3GetFMUState(me, &spare), fmi3OK);
    spare = NULL;
    EXPECT(fmi3GetFMUState(me, &spare), fmi3OK);
    fmi3FreeInstance(me);
    fmi3FreeInstance(cs);
    fmi3FreeInstance(me); /* freed already: a no-op */
    free(junk);
    printf("ok\n");
    return 0;
}
"""

SANITIZE = ("-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer")


def _sanitizers(compiler: str, tmp: Path) -> str | None:
    """None if ``compiler`` builds and runs a program with AddressSanitizer and UBSan, else why not."""
    if shutil.which(compiler) is None:
        return f"no C compiler {compiler!r}"
    (tmp / "probe.c").write_text("int main(void) { return 0; }\n")
    build = subprocess.run([compiler, *SANITIZE, str(tmp / "probe.c"), "-o", str(tmp / "probe")], capture_output=True,
                           text=True)
    if build.returncode != 0:
        return f"{compiler} cannot build with {' '.join(SANITIZE)}: {build.stderr.strip()[-300:]}"
    run = subprocess.run([str(tmp / "probe")], capture_output=True, text=True)
    if run.returncode != 0:
        return f"a program built with AddressSanitizer does not run here: {run.stderr.strip()[-300:]}"
    return None


def test_stale_and_foreign_state_pointers_are_refused_without_reading_freed_memory(built, tmp_path):
    """The FMU's own sources with a C driver, at -O2 under AddressSanitizer and UBSan: a freed state's pointer,
    a pointer that never was a state and a state of a freed instance are refused (and read nothing), a
    communication step of 1e20 is refused without an overflowing conversion, and no state leaks."""
    fmu = built[3]
    why = _sanitizers("gcc", tmp_path)
    if why:
        pytest.skip(why)
    src = Path(fmu.dir) / "sources"
    (tmp_path / "driver.c").write_text(f'#define TOKEN "{fmu.md.guid}"\n' + DRIVER)
    cmd = ["gcc", "-O2", "-g", *SANITIZE, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-Wall", "-Wextra",
           "-Wno-unused-parameter", "-Wno-unused-function", "-pthread", "-I", str(fmi_headers()), "-I", str(src),
           str(tmp_path / "driver.c"), str(src / "fmi3_model.c"), *map(str, sorted(src.glob("*casadi.c"))),
           "-o", str(tmp_path / "driver"), "-lm"]
    build = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-3000:]
    env = {"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    run = subprocess.run([str(tmp_path / "driver")], capture_output=True, text=True, timeout=120, env=env)
    if "LeakSanitizer does not work" in run.stderr:  # (under ptrace, in some sandboxes)
        env["ASAN_OPTIONS"] = "detect_leaks=0:halt_on_error=1"
        run = subprocess.run([str(tmp_path / "driver")], capture_output=True, text=True, timeout=120, env=env)
    assert "Sanitizer" not in run.stderr and "runtime error" not in run.stderr, run.stderr[-4000:]
    assert run.returncode == 0 and run.stdout.strip() == "ok", (run.stdout, run.stderr[-3000:])
    assert "is not a live state of this FMU" in run.stderr and "at most 2147483647" in run.stderr


# ---------------------------------------------------------------------------------------------
# Co-Simulation steps the FMU cannot take are refused


def _do_step(fmu: Fmu, inst, t: float, h: float) -> int:
    if fmu.fmi == 3:
        return fmu("fmi3DoStep", inst, C.c_double(t), C.c_double(h), C.c_bool(True), _b(), _b(), _b(),
                   C.byref(C.c_double()))
    return fmu("fmi2DoStep", inst, C.c_double(t), C.c_double(h), C.c_int(1))


def _slave(fmu: Fmu, t0: float = 0.0, u: float = 0.3):
    inst = fmu.new(True)
    setter = "fmi3SetFloat64" if fmu.fmi == 3 else "fmi2SetReal"
    extra = (C.c_size_t(1),) if fmu.fmi == 3 else ()
    assert fmu(setter, inst, fmu.vrs("I"), C.c_size_t(1), fmu.f64(u), *extra) == OK
    assert fmu.enter_init(inst, t0) == OK and fmu(f"fmi{fmu.fmi}ExitInitializationMode", inst) == OK, fmu.messages
    fmu.messages.clear()
    return inst


TRACK = ("net.x[0]", "net.x[1]", "net.x[2]", "y1", "y2")


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_step_it_cannot_take_is_refused_and_changes_nothing(built, fmi):
    """Before: a step of 1e12 returned OK having integrated nothing, 1e20 returned OK with outputs of 1e20."""
    fmu = built[fmi]
    inst = _slave(fmu)
    try:
        before = fmu.get(inst, *TRACK)
        limit = f"at most 2147483647 of them (a communication step of at most {2147483647 * DT:g})"
        for h, says in ((1e12, limit), (1e20, limit), (2147483648 * DT, limit), (0.0, "the step > 0"),
                        (-DT, "the step > 0"), (math.inf, "expected finite numbers"),
                        (math.nan, "expected finite numbers")):
            _the_error(fmu, _do_step(fmu, inst, 0.0, h), says)
            assert fmu.get(inst, *TRACK) == before
        assert _do_step(fmu, inst, 0.0, DT) == OK and fmu.get(inst, *TRACK) != before
    finally:
        fmu.free(inst)
    late = _slave(fmu, t0=1e17)
    try:  # 1e17 + 1 is 1e17: the step would not advance time
        _the_error(fmu, _do_step(fmu, late, 1e17, 1.0), "the step size 1 does not advance time from 1e+17")
    finally:
        fmu.free(late)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_step_late_in_time_integrates_as_early(built, fmi):
    """The diagram steps inside a communication step are counted from its length, not from the end time: at
    t = 1e11 (before: every step skipped as shorter than 1e-12 of the time) the autonomous net takes the same
    five steps as at t = 0, to the bit."""
    fmu = built[fmi]
    early, late = _slave(fmu, 0.0), _slave(fmu, 1e11)
    try:
        assert _do_step(fmu, early, 0.0, 5 * DT) == OK and _do_step(fmu, late, 1e11, 5 * DT) == OK, fmu.messages
        got, want = fmu.get(late, *TRACK), fmu.get(early, *TRACK)
        assert got == want and got != fmu.get(_slave(fmu), *TRACK)
    finally:
        fmu.free(early)
        fmu.free(late)
