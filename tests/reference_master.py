"""The co-simulation master's stepping loop as it was at b6051d7 (one getReal/setReal per
connection and step, fmpy's read_ssd and extract), kept only as the test's reference: the array
master must give the same numbers to the last bit on the project's missions."""
from pathlib import Path

import numpy as np


def _set(fmu, vr_type, value):
    vr, vtype = vr_type
    if vtype == "Real":
        fmu.setReal([vr], [float(value)])
    elif vtype == "Integer":
        fmu.setInteger([vr], [int(value)])
    elif vtype == "Boolean":
        fmu.setBoolean([vr], [value in (True, "true", "1", 1)])
    elif vtype == "String":
        fmu.setString([vr], [str(value)])


def _get(fmu, vr_type):
    vr, vtype = vr_type
    if vtype == "Real":
        return fmu.getReal([vr])[0]
    if vtype == "Integer":
        return fmu.getInteger([vr])[0]
    return fmu.getBoolean([vr])[0]


def simulate(ssp: Path, stop_time: float, step: float, algorithm: str, record: list, start_time: float = 0.0):
    import shutil

    from fmpy import extract
    from fmpy.ssp.ssd import read_ssd

    from wcr.fmi.runner import instantiate

    system = read_ssd(str(ssp)).system
    specs = []
    for element in system.elements:
        params = {}
        for b in element.parameterBindings:
            for pset in b.parameterValues:
                for p in pset.parameters:
                    params[(b.prefix or "") + p.name] = p.value
        specs.append((element.name, element.source, params))
    by_element = {name: params for name, _, params in specs}
    for b in system.parameterBindings:
        for pset in b.parameterValues:
            for p in pset.parameters:
                element, _, variable = ((b.prefix or "") + p.name).partition(".")
                by_element[element][variable] = p.value
    connections = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in system.connections]
    folder = extract(str(ssp))
    comps = []
    try:
        for name, source, params in specs:
            fmu, _, md = instantiate(Path(folder) / source, name)
            vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
            inputs = [(b_c, a, a_c) for a, a_c, b, b_c in connections if b == name]
            comps.append((name, fmu, vr, inputs))
            fmu.setupExperiment(startTime=start_time)
            fmu.enterInitializationMode()
            for pname, value in params.items():
                _set(fmu, vr[pname], value)
        by_name = {c[0]: c for c in comps}
        for c in comps:
            c[1].exitInitializationMode()
        outputs = {(a, a_c): _get(by_name[a][1], by_name[a][2][a_c]) for a, a_c, _, _ in connections}

        def sample(t):
            return (t, *[_get(by_name[s.split(".")[0]][1], by_name[s.split(".")[0]][2][s.split(".", 1)[1]])
                         for s in record])
        rows = [sample(start_time)]
        for k in range(int(round((stop_time - start_time) / step))):
            t = start_time + k * step
            frozen = dict(outputs)
            for name, fmu, vr, inputs in comps:
                source = outputs if algorithm == "gauss-seidel" else frozen
                for own, a, a_c in inputs:
                    _set(fmu, vr[own], source[(a, a_c)])
                fmu.doStep(t, step)
                for a, a_c, _, _ in connections:
                    if a == name:
                        outputs[(a, a_c)] = _get(fmu, vr[a_c])
            rows.append(sample(start_time + (k + 1) * step))
        dtype = [("time", float)] + [(s, float) for s in record]
        return np.array([tuple(float(v) for v in r) for r in rows], dtype=dtype)
    finally:
        for _, fmu, _, _ in comps:
            fmu.terminate()
            fmu.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)
