"""modelDescription.xml (FMI 2.0 and 3.0) and buildDescription.xml of an :class:`FMUModel`.

Both versions declare the same value references (:file:`c/lx_core.h`): 0 is time (an ``independent``
variable in FMI 3.0; FMI 2.0 has none), then states, their derivatives, inputs, outputs and tunable
parameters in blocks.  Each declares model exchange and co-simulation with one model identifier, FMU state
(get, set, serialize) and directional derivatives; the dependencies of outputs and derivatives on states and
inputs are the structural sparsity of the generated equations (CasADi's Jacobian sparsity).
"""

from __future__ import annotations

import json
import xml.sax.saxutils as sx

import numpy as np


#: FMI versions and interface kinds linexport writes.
FMI_VERSIONS = (2, 3)
FMU_KINDS = ("me", "cs", "both")


def _attr(value) -> str:
    return sx.quoteattr(str(value))


def _num(value: float) -> str:
    return repr(float(value))


def source_files(model, fmi_version: int) -> list[str]:
    """The C sources to compile, in the order they are listed."""
    return [f"{model.identifier}_model.c", f"lx_fmi{fmi_version}.c"]


def header_files(model) -> list[str]:
    return [f"{model.identifier}_model.h", "lx_model.h", "lx_core.h"]


class _Layout:
    """Value references of a model's variables.  FMI 2.0's 1-based variable indices are the same numbers:
    ModelVariables lists every value reference from 1 in order (time has none in FMI 2.0)."""

    def __init__(self, model):
        v = model.variables
        self.nx, self.nu, self.ny, self.np = len(v.states), len(v.inputs), len(v.outputs), len(v.parameters)
        self.vr_x = 1
        self.vr_dx = self.vr_x + self.nx
        self.vr_u = self.vr_dx + self.nx
        self.vr_y = self.vr_u + self.nu
        self.vr_p = self.vr_y + self.ny


def _dependencies(model):
    """For each derivative and output, the states and inputs it structurally depends on (0-based)."""
    import casadi as ca

    f = model.functions["ode"]
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    deps = []
    for expr in f(*args):
        rows = [([], []) for _ in range(expr.shape[0])]
        for which in range(2):
            r, c = ca.jacobian_sparsity(expr, args[which]).get_triplet()
            for i, j in zip(r, c):
                rows[i][which].append(j)
        deps.append([(sorted(a), sorted(b)) for a, b in rows])
    return deps


def model_description(model, fmi_version: int, kind: str) -> str:
    """The modelDescription.xml text of ``model`` for FMI ``fmi_version`` (2 or 3) and ``kind``."""
    lay = _Layout(model)
    deps = _dependencies(model)
    ident = model.identifier
    annotation = json.dumps(model.annotation, default=str)
    stop = _num(model.stop_time)
    tol = _num(model.tolerance)
    from ... import __version__

    tool = f"linexport {__version__}"
    me, cs = kind in ("me", "both"), kind in ("cs", "both")
    if fmi_version == 2:
        return _fmi2(model, lay, deps, ident, annotation, stop, tol, tool, me, cs)
    return _fmi3(model, lay, deps, ident, annotation, stop, tol, tool, me, cs)


def _fmi2(model, lay, deps, ident, annotation, stop, tol, tool, me, cs) -> str:
    v = model.variables
    files = "".join(f'\n      <File name="{f}"/>' for f in source_files(model, 2))
    caps = ('providesDirectionalDerivative="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
            'canNotUseMemoryManagementFunctions="true"')
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="2.0" modelName={_attr(ident)} guid={_attr(model.token)} '
           f'description={_attr(model.description)} generationTool={_attr(tool)} '
           f'variableNamingConvention="flat" numberOfEventIndicators="0">']
    if me:
        out.append(f'  <ModelExchange modelIdentifier="{ident}" completedIntegratorStepNotNeeded="true" {caps}>\n'
                   f'    <SourceFiles>{files}\n    </SourceFiles>\n  </ModelExchange>')
    if cs:
        out.append(f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
                   f'{caps}>\n    <SourceFiles>{files}\n    </SourceFiles>\n  </CoSimulation>')
    out.append(f'  <DefaultExperiment startTime="0.0" stopTime="{stop}" tolerance="{tol}"/>')
    out.append(f'  <VendorAnnotations>\n    <Tool name="org.linexport">\n      <linexport>{sx.escape(annotation)}'
               f'</linexport>\n    </Tool>\n  </VendorAnnotations>')
    out.append("  <ModelVariables>")
    # FMI 2.0 indices are positions in this list: every value reference from 1 is declared, in order
    for i, (name, x0) in enumerate(zip(v.states, v.x_start)):
        out.append(f'    <ScalarVariable name={_attr(name)} valueReference="{lay.vr_x + i}" causality="local" '
                   f'variability="continuous" initial="exact">\n      <Real start="{_num(x0)}"/>\n'
                   f'    </ScalarVariable>')
    for i, name in enumerate(v.states):
        out.append(f'    <ScalarVariable name={_attr(f"der({name})")} valueReference="{lay.vr_dx + i}" '
                   f'causality="local" variability="continuous" initial="calculated">\n'
                   f'      <Real derivative="{lay.vr_x + i}"/>\n    </ScalarVariable>')
    for i, (name, u0) in enumerate(zip(v.inputs, v.u_start)):
        out.append(f'    <ScalarVariable name={_attr(name)} valueReference="{lay.vr_u + i}" causality="input" '
                   f'variability="continuous">\n      <Real start="{_num(u0)}"/>\n    </ScalarVariable>')
    for i, name in enumerate(v.outputs):
        out.append(f'    <ScalarVariable name={_attr(name)} valueReference="{lay.vr_y + i}" causality="output" '
                   f'variability="continuous" initial="calculated">\n      <Real/>\n    </ScalarVariable>')
    for i, (name, p0) in enumerate(zip(v.parameters, v.p_start)):
        out.append(f'    <ScalarVariable name={_attr(name)} valueReference="{lay.vr_p + i}" causality="parameter" '
                   f'variability="tunable" initial="exact">\n      <Real start="{_num(p0)}"/>\n'
                   f'    </ScalarVariable>')
    out.append("  </ModelVariables>\n  <ModelStructure>")

    def unknown(vr, dep):
        idx = [lay.vr_x + j for j in dep[0]] + [lay.vr_u + j for j in dep[1]]
        return (f'      <Unknown index="{vr}" dependencies="{" ".join(map(str, idx))}"/>')

    if v.outputs:
        out.append("    <Outputs>")
        out += [unknown(lay.vr_y + i, deps[1][i]) for i in range(lay.ny)]
        out.append("    </Outputs>")
    out.append("    <Derivatives>")
    out += [unknown(lay.vr_dx + i, deps[0][i]) for i in range(lay.nx)]
    out.append("    </Derivatives>\n    <InitialUnknowns>")
    out += [unknown(lay.vr_dx + i, deps[0][i]) for i in range(lay.nx)]
    out += [unknown(lay.vr_y + i, deps[1][i]) for i in range(lay.ny)]
    out.append("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n")
    return "\n".join(out)


def _fmi3(model, lay, deps, ident, annotation, stop, tol, tool, me, cs) -> str:
    v = model.variables
    caps = ('providesDirectionalDerivatives="true" canGetAndSetFMUState="true" canSerializeFMUState="true"')
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="3.0" modelName={_attr(ident)} '
           f'instantiationToken={_attr(model.token)} description={_attr(model.description)} '
           f'generationTool={_attr(tool)} variableNamingConvention="flat">']
    if me:
        out.append(f'  <ModelExchange modelIdentifier="{ident}" needsCompletedIntegratorStep="false" {caps}/>')
    if cs:
        out.append(f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
                   f'{caps}/>')
    out.append(f'  <DefaultExperiment startTime="0.0" stopTime="{stop}" tolerance="{tol}"/>')
    out.append("  <ModelVariables>")
    out.append('    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>')
    for i, (name, x0) in enumerate(zip(v.states, v.x_start)):
        out.append(f'    <Float64 name={_attr(name)} valueReference="{lay.vr_x + i}" causality="local" '
                   f'variability="continuous" initial="exact" start="{_num(x0)}"/>')
    for i, name in enumerate(v.states):
        out.append(f'    <Float64 name={_attr(f"der({name})")} valueReference="{lay.vr_dx + i}" causality="local" '
                   f'variability="continuous" initial="calculated" derivative="{lay.vr_x + i}"/>')
    for i, (name, u0) in enumerate(zip(v.inputs, v.u_start)):
        out.append(f'    <Float64 name={_attr(name)} valueReference="{lay.vr_u + i}" causality="input" '
                   f'variability="continuous" start="{_num(u0)}"/>')
    for i, name in enumerate(v.outputs):
        out.append(f'    <Float64 name={_attr(name)} valueReference="{lay.vr_y + i}" causality="output" '
                   f'variability="continuous" initial="calculated"/>')
    for i, (name, p0) in enumerate(zip(v.parameters, v.p_start)):
        out.append(f'    <Float64 name={_attr(name)} valueReference="{lay.vr_p + i}" causality="parameter" '
                   f'variability="tunable" initial="exact" start="{_num(p0)}"/>')
    out.append("  </ModelVariables>\n  <ModelStructure>")

    def unknown(tag, vr, dep):
        idx = [lay.vr_x + j for j in dep[0]] + [lay.vr_u + j for j in dep[1]]
        return f'    <{tag} valueReference="{vr}" dependencies="{" ".join(map(str, idx))}"/>'

    out += [unknown("Output", lay.vr_y + i, deps[1][i]) for i in range(lay.ny)]
    out += [unknown("ContinuousStateDerivative", lay.vr_dx + i, deps[0][i]) for i in range(lay.nx)]
    out += [unknown("InitialUnknown", lay.vr_dx + i, deps[0][i]) for i in range(lay.nx)]
    out += [unknown("InitialUnknown", lay.vr_y + i, deps[1][i]) for i in range(lay.ny)]
    out.append("  </ModelStructure>")
    out.append(f'  <Annotations>\n    <Annotation type="org.linexport">{sx.escape(annotation)}</Annotation>\n'
               f'  </Annotations>')
    out.append("</fmiModelDescription>\n")
    return "\n".join(out)


def build_description(model) -> str:
    """sources/buildDescription.xml (FMI 3.0)."""
    files = "".join(f'\n      <SourceFile name="{f}"/>' for f in source_files(model, 3))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model.identifier}">\n'
            f'    <SourceFileSet language="C99">{files}\n    </SourceFileSet>\n'
            '  </BuildConfiguration>\n</fmiBuildDescription>\n')


def lx_model_header(model) -> str:
    """lx_model.h: sizes, start values and the generated functions' names for lx_core.h."""
    v, ident = model.variables, model.identifier

    def init(values):
        values = np.asarray(values, dtype=float).ravel()
        return "{" + ", ".join(_num(x) for x in (values if values.size else [0.0])) + "}"

    lines = ["/* generated by linexport: the model's sizes, start values and equations for lx_core.h */",
             "#ifndef LX_MODEL_H", "#define LX_MODEL_H", f'#include "{ident}_model.h"',
             f"#define LX_NX {len(v.states)}", f"#define LX_NU {len(v.inputs)}",
             f"#define LX_NY {len(v.outputs)}", f"#define LX_NP {len(v.parameters)}",
             f"#define LX_LINEAR {1 if model.linear else 0}", f"#define LX_TOLERANCE {_num(model.tolerance)}",
             f'#define LX_TOKEN "{model.token}"',
             f"#define LX_X_START {init(v.x_start)}", f"#define LX_U_START {init(v.u_start)}",
             f"#define LX_P_START {init(v.p_start)}"]
    for key in model.functions:
        lines += [f"#define LX_F_{key.upper()} {ident}_{key}", f"#define LX_F_{key.upper()}_WORK {ident}_{key}_work"]
    lines.append("#endif")
    return "\n".join(lines) + "\n"
